"""LagBioPN: Lagrangian inverse-dynamics prior τ_bio = M q̈ + C q̇ + g and its losses (Eq. 6-9)."""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from core.nets.mlp import mlp


def inverse_dynamics(
    mass_fn: Callable[[Array], Array],
    potential_fn: Callable[[Array], Array],
    q: Array,
    qd: Array,
    qdd: Array,
) -> tuple[Array, dict[str, Array]]:
    """τ = M(q) q̈ + C(q, q̇) q̇ + ∇V(q) with C from the Christoffel symbols of M by autodiff.

    c_i = Σ_jk (∂M_ij/∂q_k − ½ ∂M_jk/∂q_i) q̇_j q̇_k = (Ṁ q̇)_i − ½ ∂(q̇ᵀ M q̇)/∂q_i, where
    Ṁ = Σ_k ∂M/∂q_k q̇_k is one forward-mode product: O(1) passes instead of the n³ tensor.

    Returns:
      tau (n,), and {"M": (n, n), "cqd": (n,) C q̇, "g": (n,)}.
    """
    m, m_dot = jax.jvp(mass_fn, (q,), (qd,))
    kin_grad = jax.grad(lambda qq: qd @ mass_fn(qq) @ qd)(q)
    cqd = m_dot @ qd - 0.5 * kin_grad
    g = jax.grad(potential_fn)(q)
    return m @ qdd + cqd + g, {"M": m, "cqd": cqd, "g": g}


def christoffel_cqd(mass_fn: Callable[[Array], Array], q: Array, qd: Array) -> Array:
    """C q̇ by the explicit triple sum over ∂M_ij/∂q_k (n³ memory; a reference for tests)."""
    dm = jax.jacfwd(mass_fn)(q)  # dm[i, j, k] = ∂M_ij/∂q_k
    return jnp.einsum("ijk,j,k->i", dm, qd, qd) - 0.5 * jnp.einsum("jki,j,k->i", dm, qd, qd)


def tril_from_vector(v: Array, n: int) -> Array:
    """Lower-triangular (n, n) from n(n+1)/2 entries, diagonal made positive by softplus."""
    rows, cols = jnp.tril_indices(n)
    raw = jnp.zeros((n, n), v.dtype).at[rows, cols].set(v)
    return jnp.tril(raw, -1) + jnp.diag(jax.nn.softplus(jnp.diag(raw)))


class LagBioPN(eqx.Module):
    """The prior: L(q, c) (lower-triangular, softplus diagonal), V_ψ(q, c), gate logit λ̃(z̃).

    M = inertia_scale·L Lᵀ + ε_M I (Eq. 6), g = ∇_q V (c, the optional prior context, is held
    constant when differentiating), λ_bio = λ_max σ(λ̃). ψ = (l_net, v_net) is fitted offline by
    `core.nets.distill.distill` and frozen during execution; the gate is trained there."""

    l_net: eqx.nn.MLP
    v_net: eqx.nn.MLP
    gate: eqx.nn.MLP
    n: int = eqx.field(static=True)
    n_ctx: int = eqx.field(static=True)
    eps_m: float = eqx.field(static=True)
    inertia_scale: float = eqx.field(static=True)
    potential_scale_j: float = eqx.field(static=True)
    lambda_max: float = eqx.field(static=True)

    @classmethod
    def init(
        cls,
        key: Array,
        n: int,
        n_ctx: int,
        zt_dim: int,
        width: int,
        depth: int,
        *,
        eps_m: float,
        inertia_scale: float,
        potential_scale_j: float,
        lambda_max: float,
    ) -> LagBioPN:
        """A fresh prior; the gate starts at λ_bio = λ_max/2 for every input."""
        k_l, k_v, k_g = jax.random.split(key, 3)
        l_net = mlp(n + n_ctx, n * (n + 1) // 2, width, depth, key=k_l)
        v_net = mlp(n + n_ctx, "scalar", width, depth, key=k_v)
        gate = mlp(zt_dim, "scalar", width, depth, key=k_g, zero_last=True, final_bias=0.0)
        return cls(
            l_net, v_net, gate, n, n_ctx, eps_m, inertia_scale, potential_scale_j, lambda_max
        )

    def _in(self, q: Array, ctx: Array | None) -> Array:
        if jnp.shape(q) != (self.n,):
            raise ValueError(f"LagBioPN: q has shape {jnp.shape(q)}, expected ({self.n},)")
        if self.n_ctx == 0:
            return q
        if ctx is None or jnp.shape(ctx) != (self.n_ctx,):
            got = None if ctx is None else jnp.shape(ctx)
            raise ValueError(f"LagBioPN: ctx is {got}, expected shape ({self.n_ctx},)")
        return jnp.concatenate([q, ctx.astype(q.dtype)])

    def chol(self, q: Array, ctx: Array | None = None) -> Array:
        """L(q) (n, n), lower-triangular with positive diagonal."""
        return tril_from_vector(self.l_net(self._in(q, ctx)), self.n)

    def mass_matrix(self, q: Array, ctx: Array | None = None) -> Array:
        """M(q) = s·L Lᵀ + ε_M I [kg·m²]: symmetric, eigenvalues ≥ ε_M."""
        lm = self.chol(q, ctx)
        return self.inertia_scale * (lm @ lm.T) + self.eps_m * jnp.eye(self.n, dtype=q.dtype)

    def potential(self, q: Array, ctx: Array | None = None) -> Array:
        """V_ψ(q) [J], scalar."""
        return self.potential_scale_j * self.v_net(self._in(q, ctx))

    def tau_bio(self, q: Array, qd: Array, qdd: Array, ctx: Array | None = None) -> Array:
        """τ_bio (n,) [N·m] of Eq. 7 at (q, q̇, q̈)."""
        return self.terms(q, qd, qdd, ctx)[0]

    def terms(self, q, qd, qdd, ctx=None) -> tuple[Array, dict[str, Array]]:
        """τ_bio and its parts {"M", "cqd", "g"}."""
        return inverse_dynamics(
            lambda qq: self.mass_matrix(qq, ctx), lambda qq: self.potential(qq, ctx), q, qd, qdd
        )

    def gate_lambda(self, z_tilde: Array) -> Array:
        """λ_bio = λ_max σ(λ̃(z̃)), scalar in (0, λ_max)."""
        return self.lambda_max * jax.nn.sigmoid(self.gate(z_tilde))


class AnalyticPrior(eqx.Module):
    """The same prior with given L(q) and V(q) callables (for tests against closed forms):
    M = L Lᵀ + ε_M I (ε_M ≥ 0 here), g = ∇V, C from the same Christoffel autodiff."""

    chol_fn: Callable[[Array], Array] = eqx.field(static=True)
    potential_fn: Callable[[Array], Array] = eqx.field(static=True)
    eps_m: float = eqx.field(static=True, default=0.0)

    def mass_matrix(self, q: Array, ctx: Array | None = None) -> Array:
        lm = self.chol_fn(q)
        return lm @ lm.T + self.eps_m * jnp.eye(q.shape[0], dtype=q.dtype)

    def potential(self, q: Array, ctx: Array | None = None) -> Array:
        return self.potential_fn(q)

    def terms(self, q, qd, qdd, ctx=None) -> tuple[Array, dict[str, Array]]:
        return inverse_dynamics(self.mass_matrix, self.potential, q, qd, qdd)

    def tau_bio(self, q: Array, qd: Array, qdd: Array, ctx: Array | None = None) -> Array:
        return self.terms(q, qd, qdd, ctx)[0]


# ---- losses (Eq. 8-9) -------------------------------------------------------------------


def soft_pos(x: Array, beta: float) -> Array:
    """(x)_{+,β} = β⁻¹ log(1 + exp(βx)), a smooth max(x, 0)."""
    return jax.nn.softplus(beta * x) / beta


def power_proxy(tau: Array, qd: Array, beta: float) -> Array:
    """p̂(τ, q̇) = (τᵀ q̇)_{+,β} [W]: the smooth positive joint power."""
    return soft_pos(jnp.dot(tau, qd), beta)


def _tau_power_loss(tau_a, tau_b, qd, *, weight_p, beta, tau_scale_nm, power_scale_w) -> Array:
    """‖(τ_a − τ_b)/s_τ‖² + w_p ((p̂(τ_a) − p̂(τ_b))/s_p)²."""
    err = jnp.sum(((tau_a - tau_b) / tau_scale_nm) ** 2)
    dp = (power_proxy(tau_a, qd, beta) - power_proxy(tau_b, qd, beta)) / power_scale_w
    return err + weight_p * dp**2


def dist_loss(
    prior, q, qd, qdd, tau, ctx=None, *, lambda_p, beta, tau_scale_nm=1.0, power_scale_w=1.0
) -> Array:
    """L_dist(t) of Eq. 8 for one teacher sample (q, q̇, q̈, τ^T): scalar."""
    tau_bio = prior.tau_bio(q, qd, qdd, ctx)
    return _tau_power_loss(
        tau_bio,
        tau,
        qd,
        weight_p=lambda_p,
        beta=beta,
        tau_scale_nm=tau_scale_nm,
        power_scale_w=power_scale_w,
    )


def bio_step_loss(
    tau, tau_bio, qd, lambda_bio, *, rho_p, beta, tau_scale_nm=1.0, power_scale_w=1.0
) -> Array:
    """λ_bio(t) ℓ_bio(t) of Eq. 9 for one step (multiply by Δt and sum for L_bio)."""
    ell = _tau_power_loss(
        tau,
        tau_bio,
        qd,
        weight_p=rho_p,
        beta=beta,
        tau_scale_nm=tau_scale_nm,
        power_scale_w=power_scale_w,
    )
    return lambda_bio * ell


def gate_step_loss(lambda_bio, *, lambda_min, eta_lambda, beta) -> Array:
    """η_λ (λ_min − λ_bio)²_{+,β} of Eq. 9 for one step (× Δt and summed gives L_λ)."""
    return eta_lambda * soft_pos(lambda_min - lambda_bio, beta) ** 2
