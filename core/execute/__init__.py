"""Module B: physics execution in MJX with BPTT-optimised feed-forward torques (paper §2.2)."""

from core.execute.engine import METHODS, Compiled, OptimResult, compile_fns, optimise
from core.execute.layout import (
    DraftArrays,
    Layout,
    SimArrays,
    make_draft_arrays,
    make_layout,
    make_sim_arrays,
)
from core.execute.losses import TERMS, LossWeights, default_weights, loss_terms, objective
from core.execute.rollout import Controller, initial_data, rollout

__all__ = [
    "METHODS",
    "TERMS",
    "Compiled",
    "Controller",
    "DraftArrays",
    "Layout",
    "LossWeights",
    "OptimResult",
    "SimArrays",
    "compile_fns",
    "default_weights",
    "initial_data",
    "loss_terms",
    "make_draft_arrays",
    "make_layout",
    "make_sim_arrays",
    "objective",
    "optimise",
    "rollout",
]
