"""Small, tested fixes to mujoco-mjx 3.17.0 that make reverse-mode gradients usable.

Applied on import of core.model (idempotent). Each patch checks the pinned version and the
upstream source it replaces, and refuses loudly when either has changed.

1. `collision_convex._closest_segment_point_plane` guards its division only for denom == 0.
   When a box edge is almost parallel to a clipping plane (a box resting on a box), denom is
   ~1e-15: the forward pass clips t and is fine, but the backward pass yields 0 * inf = NaN.
   The patch uses a double `where` (|denom| <= 1e-6 -> t = 0), so neither pass divides by a
   tiny number.
2. `solver.solve` runs Newton/CG in `jax.lax.while_loop` when opt.iterations > 1, which is not
   reverse-differentiable (mujoco #2259). The patch runs the same body/cond under MJX's own
   fixed-length `solver._while_loop_scan` (no-ops once converged), which jax.grad can handle.
   Under vmap (core.evaluate.batched) its lax.cond becomes a select and the body also runs on
   converged elements; JAX gates the cond's operands (select(pred, x, stop_gradient(x)),
   jax#1052), so that body's derivatives never reach the gradient (tested). Do not replace
   the cond by a where-masked update: that runs the body's derivatives on converged states
   unbatched too (NaN where the body is singular there, e.g. a sqrt at 0).
3. `solver._LSPoint.create` (the line search's point), elliptic cones only: the middle-zone
   terms t1 = (uv + α·vv)/t and t2 = vv/t − (uv + α·vv)·t1/tsqr are evaluated everywhere with
   t and tsqr bumped to 1e-15 where they are 0, then masked by dm·middle_zone; the forward
   pass is fine but the backward pass overflows float32 (0 % finite gradient entries through
   one mjx.step at rest, `bench/diag_elliptic_grad.py`). The patch evaluates them on
   where(middle_zone, t, 1) and takes sqrt on where(tsqr > 0, tsqr, 1) (double `where`): the
   same forward values, finite gradients. Pyramidal models run the upstream function.
"""

from __future__ import annotations

import hashlib
import inspect

import jax
import mujoco
from jax import numpy as jp
from mujoco.mjx._src import collision_convex, solver
from mujoco.mjx._src.types import ConeType, DisableBit, OptionJAX, SolverType

PINNED_MJX_VERSION = "3.17.0"
DENOM_EPS = 1e-6
# sha256 (first 16 hex) of the upstream function sources these patches replace
_UPSTREAM_SHA = {
    "_closest_segment_point_plane": "d86e947b83ab0d53",
    "solve": "15e8939f33c59a0e",
    "_LSPoint.create": "dc57c3118f5a478c",
}
_applied = False


class PatchError(RuntimeError):
    """The installed mujoco-mjx is not the version these patches were written for."""


def _sha(fn) -> str:
    return hashlib.sha256(inspect.getsource(fn).encode()).hexdigest()[:16]


def _mjx_version() -> str:
    from importlib.metadata import version

    return version("mujoco-mjx")


def closest_segment_point_plane(a, b, p0, plane_normal):
    """Closest point of segment ab to the plane (p0, n); NaN-free gradients when ab ∥ plane."""
    n = plane_normal
    d = jp.sum(p0 * n)
    denom = jp.sum(n * (b - a))
    small = jp.abs(denom) <= DENOM_EPS
    safe_denom = jp.where(small, 1.0, denom)  # inner where: never divide by a tiny number
    t = jp.where(small, 0.0, (d - jp.sum(n * a)) / safe_denom)
    t = jp.clip(t, 0, 1)
    return a + t * (b - a)


def solve(m, d):
    """solver.solve with the outer while_loop replaced by a fixed-length scan."""
    if not isinstance(m.opt._impl, OptionJAX):
        raise ValueError("solve requires JAX backend implementation.")

    def cond(ctx):
        improvement = solver._rescale(m, d, ctx.prev_cost - ctx.cost)
        gradient = solver._rescale(m, d, solver.math.norm(ctx.grad))
        done = ctx.solver_niter >= m.opt.iterations
        done |= improvement < m.opt.tolerance
        done |= gradient < m.opt.tolerance
        return ~done

    def body(ctx):
        ctx = solver._linesearch(m, d, ctx)
        prev_grad, prev_mgrad = ctx.grad, ctx.Mgrad
        ctx = solver._update_constraint(m, d, ctx)
        ctx = solver._update_gradient(m, d, ctx)
        if m.opt.solver == SolverType.NEWTON:
            search = -ctx.Mgrad
        else:
            beta = jp.dot(ctx.grad, ctx.Mgrad - prev_mgrad)
            beta = beta / jp.maximum(mujoco.mjMINVAL, jp.dot(prev_grad, prev_mgrad))
            beta = jp.maximum(0, beta)
            search = -ctx.Mgrad + beta * ctx.search
        return ctx.replace(search=search, solver_niter=ctx.solver_niter + 1)

    qacc = d.qacc_smooth
    if not m.opt.disableflags & DisableBit.WARMSTART:
        warm = solver.Context.create(m, d.replace(qacc=d.qacc_warmstart), grad=False)
        smth = solver.Context.create(m, d.replace(qacc=d.qacc_smooth), grad=False)
        qacc = jp.where(warm.cost < smth.cost, d.qacc_warmstart, d.qacc_smooth)
    d = d.replace(qacc=qacc)
    ctx = solver.Context.create(m, d)
    if m.opt.iterations == 1:
        ctx = body(ctx)
    else:
        ctx = solver._while_loop_scan(cond, body, ctx, m.opt.iterations)
    return d.tree_replace(
        {
            "qfrc_constraint": ctx.qfrc_constraint,
            "qacc": ctx.qacc,
            "_impl.efc_force": ctx.efc_force,
        }
    )


def upstream_fingerprints() -> dict[str, str]:
    """Hashes of the upstream sources (unpatched originals)."""
    return {"_closest_segment_point_plane": _sha(_ORIG_CSPP), "solve": _sha(_ORIG_SOLVE),
            "_LSPoint.create": _sha(_ORIG_LSP_CREATE)}  # fmt: skip


def _safe_div_where(mask, num, den):
    return num / jp.where(mask, den, 1.0)


def ls_point_create(cls, m, d, ctx, alpha, jv, quad, quad_gauss, uu, v0, uv, vv):
    """solver._LSPoint.create with NaN-free gradients on elliptic cones (patch 3)."""
    if m.opt.cone != ConeType.ELLIPTIC:
        return _ORIG_LSP_CREATE.__func__(cls, m, d, ctx, alpha, jv, quad, quad_gauss, uu, v0,
                                         uv, vv)  # fmt: skip
    cost, deriv_0, deriv_1 = 0.0, 0.0, 0.0
    quad_total = quad_gauss
    x = ctx.Jaref + alpha * jv
    active = (x < 0).at[: d._impl.ne + d._impl.nf].set(True)
    dof_fl, ten_fl = m._impl.dof_hasfrictionloss, m._impl.tendon_hasfrictionloss
    if (dof_fl.any() or ten_fl.any()) and not (m.opt.disableflags & DisableBit.FRICTIONLOSS):
        f = d._impl.efc_frictionloss
        r = 1.0 / (d._impl.efc_D + (d._impl.efc_D == 0.0) * mujoco.mjMINVAL)
        rf, z = r * f, jp.zeros_like(f)
        linear_neg = (x <= -rf)[:, None]
        linear_pos = (x >= rf)[:, None]
        qf = linear_neg * jp.array([f * (-0.5 * rf - ctx.Jaref), -f * jv, z]).T
        qf += linear_pos * jp.array([f * (-0.5 * rf + ctx.Jaref), f * jv, z]).T
        quad = jp.where((linear_neg | linear_pos) & (f[:, None] > 0), qf, quad)
    mu, u0 = ctx.fri[:, 0], ctx.u[:, 0]
    n = u0 + alpha * v0
    tsqr = uu + alpha * (2 * uv + alpha * vv)
    pos = tsqr > 0
    t = jp.where(pos, jp.sqrt(jp.where(pos, tsqr, 1.0)), 0.0)  # tangential force
    bottom_zone = (~pos & (n < 0)) | (pos & ((mu * n + t) <= 0))
    middle_zone = pos & (n < (mu * t)) & ((mu * n + t) > 0)
    dim1 = d._impl.contact.efc_address[d._impl.contact.dim == 1]
    nefl = d._impl.ne + d._impl.nf + d._impl.nl
    active = active.at[nefl:].set(False).at[dim1].set(active[dim1])
    quad_total += jp.sum(jax.vmap(jp.multiply)(quad, active), axis=0)
    efc_elliptic = d._impl.contact.efc_address[d._impl.contact.dim > 1]
    quad_total += jp.sum(jax.vmap(jp.multiply)(quad[efc_elliptic], bottom_zone), axis=0)
    # middle zone, on safe denominators (upstream: t, tsqr bumped by 1e-15 where 0)
    n1 = v0
    t1 = _safe_div_where(middle_zone, uv + alpha * vv, t)
    t2 = _safe_div_where(middle_zone, vv, t) - _safe_div_where(
        middle_zone, (uv + alpha * vv) * t1, tsqr
    )
    dm = ctx.dm * middle_zone
    nmt = n - mu * t
    cost = 0.5 * jp.sum(dm * jp.square(nmt))
    deriv_0 = jp.sum(dm * nmt * (n1 - mu * t1))
    deriv_1 = jp.sum(dm * (jp.square(n1 - mu * t1) - nmt * mu * t2))
    alpha_sq = alpha * alpha
    cost += alpha_sq * quad_total[2] + alpha * quad_total[1] + quad_total[0]
    deriv_0 += 2 * alpha * quad_total[2] + quad_total[1]
    deriv_1 += 2 * quad_total[2] + (quad_total[2] == 0) * mujoco.mjMINVAL
    return cls(alpha=alpha, cost=cost, deriv_0=deriv_0, deriv_1=deriv_1)


_ORIG_CSPP = collision_convex._closest_segment_point_plane
_ORIG_SOLVE = solver.solve
_ORIG_LSP_CREATE = solver._LSPoint.__dict__["create"]


def apply() -> None:
    """Install the three patches (idempotent); PatchError if mjx is not the pinned version."""
    global _applied
    if _applied:
        return
    ver = _mjx_version()
    if ver != PINNED_MJX_VERSION:
        raise PatchError(
            f"core.mjx_patches was written for mujoco-mjx {PINNED_MJX_VERSION}, found {ver}: "
            "re-check collision_convex._closest_segment_point_plane and solver.solve upstream"
        )
    for name, want in _UPSTREAM_SHA.items():
        got = upstream_fingerprints()[name]
        if want and got != want:
            raise PatchError(f"upstream mjx {name} changed (sha {got} != {want}); re-check it")
    if not hasattr(solver, "_while_loop_scan"):
        raise PatchError("mjx solver has no _while_loop_scan; the scan patch cannot apply")
    collision_convex._closest_segment_point_plane = closest_segment_point_plane
    solver.solve = solve
    solver._LSPoint.create = classmethod(ls_point_create)
    _applied = True


def revert() -> None:
    """Restore the upstream functions (tests use this to show what the patches fix)."""
    global _applied
    collision_convex._closest_segment_point_plane = _ORIG_CSPP
    solver.solve = _ORIG_SOLVE
    solver._LSPoint.create = _ORIG_LSP_CREATE
    _applied = False
