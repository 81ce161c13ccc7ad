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
"""

from __future__ import annotations

import hashlib
import inspect

import mujoco
from jax import numpy as jp
from mujoco.mjx._src import collision_convex, solver
from mujoco.mjx._src.types import DisableBit, OptionJAX, SolverType

PINNED_MJX_VERSION = "3.17.0"
DENOM_EPS = 1e-6
# sha256 (first 16 hex) of the upstream function sources these patches replace
_UPSTREAM_SHA = {
    "_closest_segment_point_plane": "d86e947b83ab0d53",
    "solve": "15e8939f33c59a0e",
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
    return {"_closest_segment_point_plane": _sha(_ORIG_CSPP), "solve": _sha(_ORIG_SOLVE)}


_ORIG_CSPP = collision_convex._closest_segment_point_plane
_ORIG_SOLVE = solver.solve


def apply() -> None:
    """Install both patches (idempotent); PatchError if mjx is not the pinned version."""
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
    _applied = True


def revert() -> None:
    """Restore the upstream functions (tests use this to show what the patches fix)."""
    global _applied
    collision_convex._closest_segment_point_plane = _ORIG_CSPP
    solver.solve = _ORIG_SOLVE
    _applied = False
