"""PCRNN: bounded residual torque Δτ and impedance modulation α_d from z̃ (paper Eq. 4)."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from core.nets.mlp import mlp, run_mlp


class PCRNN(eqx.Module):
    """Δτ = ε_τ ⊙ tanh(MLP^Δτ(z̃)),  α_d = α_min + (α_max − α_min) σ(MLP^α(z̃)), per actuator.

    One shared trunk with a (2·n_act) head; the head's weights start at zero and its bias is
    chosen so Δτ = 0 and α_d = 1 exactly at init. `eps_tau` is an array leaf (N·m when the
    torque limits were given to init, else in units of each actuator's limit); it is never
    trained (`trainable_filter` leaves it out)."""

    net: eqx.nn.MLP
    eps_tau: Array  # (n_act,)
    alpha_min: float = eqx.field(static=True)
    alpha_max: float = eqx.field(static=True)
    n_act: int = eqx.field(static=True)

    @classmethod
    def init(
        cls,
        key: Array,
        zt_dim: int,
        n_act: int,
        width: int,
        depth: int,
        *,
        eps_tau: Array,
        alpha_min: float,
        alpha_max: float,
    ) -> PCRNN:
        """A fresh PCRNN whose outputs are Δτ = 0, α_d = 1 for every input."""
        u = (1.0 - alpha_min) / (alpha_max - alpha_min)  # σ(b) = u gives α_d = 1
        b_alpha = math.log(u / (1.0 - u))
        bias = jnp.concatenate([jnp.zeros(n_act), jnp.full((n_act,), b_alpha, jnp.float32)])
        net = mlp(zt_dim, 2 * n_act, width, depth, key=key, zero_last=True, final_bias=bias)
        eps = jnp.broadcast_to(jnp.asarray(eps_tau, jnp.float32), (n_act,))
        return cls(net, eps, alpha_min, alpha_max, n_act)

    def __call__(self, z_tilde: Array, net_dtype: str = "float32") -> tuple[Array, Array]:
        """(Δτ (n_act,), α_d (n_act,)); |Δτ_i| ≤ ε_τ,i and α_min ≤ α_d ≤ α_max by construction
        (the bounds are applied in float32 whatever `net_dtype` the MLP computes in)."""
        out = run_mlp(self.net, z_tilde, net_dtype)
        raw_tau, raw_alpha = out[: self.n_act], out[self.n_act :]
        eps = jax.lax.stop_gradient(self.eps_tau).astype(out.dtype)
        delta_tau = eps * jnp.tanh(raw_tau)
        alpha_d = self.alpha_min + (self.alpha_max - self.alpha_min) * jax.nn.sigmoid(raw_alpha)
        return delta_tau, alpha_d

    def off(self, dtype=jnp.float32) -> tuple[Array, Array]:
        """The ablation's outputs: Δτ ≡ 0, α_d ≡ 1."""
        return jnp.zeros((self.n_act,), dtype), jnp.ones((self.n_act,), dtype)
