"""BSNN: budgeted, temperature-scaled softmax schedule of the objective weights (paper Eq. 5)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from core.nets.config import OMEGA
from core.nets.mlp import mlp, run_mlp

_LOG_FLOOR = 1e-6  # a constant weight of 0 starts the softmax at ≈ 1e-6 of the budget


def constant_schedule(const_weights: tuple[float, ...], w_tot: float) -> tuple[Array, Array]:
    """(π, w) of the ablation: the tuned constants normalised to sum to the same budget."""
    c = jnp.asarray(const_weights, jnp.float32)
    pi = c / jnp.sum(c)
    return pi, w_tot * pi


class BSNN(eqx.Module):
    """π_k = softmax(MLP(z̃_k) / T) over Ω = (t, c, g, p, e, s); w_k = w_tot · π_k.

    The last layer starts at zero weights and bias T·log(π_const), so at init BSNN outputs the
    tuned constant schedule of the no-bsnn ablation for every input."""

    net: eqx.nn.MLP
    temperature: float = eqx.field(static=True)
    w_tot: float = eqx.field(static=True)

    @classmethod
    def init(
        cls,
        key: Array,
        zt_dim: int,
        width: int,
        depth: int,
        *,
        temperature: float,
        w_tot: float,
        const_weights: tuple[float, ...],
    ) -> BSNN:
        c = np.asarray(const_weights, np.float64)
        pi0 = np.maximum(c / c.sum(), _LOG_FLOOR)
        bias = jnp.asarray(temperature * np.log(pi0), jnp.float32)
        net = mlp(zt_dim, len(OMEGA), width, depth, key=key, zero_last=True, final_bias=bias)
        return cls(net, temperature, w_tot)

    def __call__(self, z_tilde: Array, net_dtype: str = "float32") -> tuple[Array, Array]:
        """(π (6,), w (6,)): π ≥ 0, Σπ = 1, Σw = w_tot (the softmax in float32 whatever
        `net_dtype` the MLP computes in)."""
        pi = jax.nn.softmax(run_mlp(self.net, z_tilde, net_dtype) / self.temperature)
        return pi, self.w_tot * pi


def entropy(pi: Array) -> Array:
    """H(π) = −Σ π log π (0·log 0 taken as 0)."""
    return -jnp.sum(jnp.where(pi > 0, pi * jnp.log(jnp.where(pi > 0, pi, 1.0)), 0.0), axis=-1)


def schedule_loss(pis: Array, lambda_ent: float, lambda_sm: float) -> Array:
    """L_sch = −λ_ent Σ_{k=0}^{H−1} H(π_k) + λ_sm Σ_{k=1}^{H−1} ‖π_k − π_{k−1}‖² (Eq. 5).

    Args:
      pis: (H, 6) schedule over the horizon.
    Returns:
      scalar.
    """
    if pis.ndim != 2 or pis.shape[-1] != len(OMEGA):
        raise ValueError(f"schedule_loss: pis has shape {pis.shape}, expected (H, {len(OMEGA)})")
    ent = jnp.sum(entropy(pis))
    smooth = jnp.sum((pis[1:] - pis[:-1]) ** 2)
    return -lambda_ent * ent + lambda_sm * smooth
