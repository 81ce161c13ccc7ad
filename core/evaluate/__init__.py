"""Evaluation: trial generator, batched (vmapped, sharded) execution, eval tables, sweeps.

Library entry points (JSON-safe dicts, for core.runner and the CLI)::

    run_eval(spec, trials=N, seeds=K, methods=[...], out_dir=DIR)   # Table 3, Figs 2–4
    run_sweep(spec, mass_kg=[...], friction=[...], replays=R, out_dir=DIR)  # envelope, Fig. 5

Imports stay light here; JAX loads when a run starts.
"""

from __future__ import annotations

from typing import Any


def run_eval(spec: Any, **kw: Any) -> dict[str, Any]:
    """See core.evaluate.eval.run_eval."""
    from core.evaluate.eval import run_eval as f

    return f(spec, **kw)


def run_sweep(spec: Any, **kw: Any) -> dict[str, Any]:
    """See core.evaluate.sweep.run_sweep."""
    from core.evaluate.sweep import run_sweep as f

    return f(spec, **kw)


__all__ = ["run_eval", "run_sweep"]
