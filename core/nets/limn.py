"""LiMN: liquid time-constant latent memory h, updated by forward Euler (paper §2.2.4)."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from core.nets.mlp import mlp


def _inv_softplus(y: float) -> float:
    return math.log(math.expm1(y))


class LiMN(eqx.Module):
    """h_{k+1} = h_k + Δt f_ρ(h_k, z_k) with the liquid time-constant cell
    f = −(1/τ + g(h, z)) ⊙ h + g(h, z) ⊙ A,  g = σ(MLP([h, z])) ∈ (0, 1),
    τ = τ_min + softplus(τ_raw) [s].  With Δt(1/τ_min + 1) ≤ 1 (checked by NetConfig) each
    step is a convex combination of h and A, so |h_i| ≤ max(|h_0,i|, |A_i|) for any z."""

    gate: eqx.nn.MLP
    tau_raw: Array  # (d_h,)
    attractor: Array  # (d_h,) A
    dt_s: float = eqx.field(static=True)
    tau_min_s: float = eqx.field(static=True)
    d_h: int = eqx.field(static=True)

    @classmethod
    def init(
        cls,
        key: Array,
        z_dim: int,
        d_h: int,
        width: int,
        depth: int,
        *,
        dt_s: float,
        tau_min_s: float,
        tau_init_s: float,
    ) -> LiMN:
        """A fresh cell; time constants start at tau_init_s, attractor A ~ U(−1, 1)."""
        k_gate, k_a = jax.random.split(key)
        gate = mlp(d_h + z_dim, d_h, width, depth, key=k_gate)
        tau_raw = jnp.full((d_h,), _inv_softplus(tau_init_s - tau_min_s), jnp.float32)
        attractor = jax.random.uniform(k_a, (d_h,), minval=-1.0, maxval=1.0)
        return cls(gate, tau_raw, attractor, dt_s, tau_min_s, d_h)

    def initial_state(self, dtype=jnp.float32) -> Array:
        """h at trajectory start (reset to zero)."""
        return jnp.zeros((self.d_h,), dtype)

    def time_constants_s(self) -> Array:
        return self.tau_min_s + jax.nn.softplus(self.tau_raw)

    def rate(self, h: Array, z: Array) -> Array:
        """f_ρ(h, z) = dh/dt."""
        g = jax.nn.sigmoid(self.gate(jnp.concatenate([h, z.astype(h.dtype)])))
        return -(1.0 / self.time_constants_s() + g) * h + g * self.attractor

    def __call__(self, h: Array, z: Array) -> Array:
        """One forward-Euler step: h_{k+1}."""
        return h + self.dt_s * self.rate(h, z)
