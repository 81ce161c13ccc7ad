"""Static balance of a draft: keep the whole-body centre of mass (worker + held object) over the
support of the planted feet, by shifting the pelvis (the limbs are then re-corrected onto
their feet and palm targets).

Why: the executed humanoid fell forward at the nominal grasp/lift with the root residual at
5 % of body weight. Measured on the nominal draft before this pass: the combined COM passed
5 cm beyond the toes at the grasp (support x in [0.940, 1.177] m, COM x 0.888 m) and 11 cm
behind the heels in the retreat; no joint torque within strength can hold such a pose (the
feet cannot push the centre of pressure outside the soles), only the residual.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core.draft.frames import rz

MARGIN_M = 0.04  # COM kept this far inside the sole bounding box of the planted feet
ITERS = 4  # shift -> re-correct passes. On (session 3): measured in the C reference of the
# execution law (5 % BW residual, slower reach/lift stages, knee zeta 0.1) the fall moved from
# frame 102 to 137 and the box rose 0.22 m instead of 0.07 m; the pass now runs over the pick-up
# only (the drafter's `until_s`) and frees the pelvis in the correction elsewhere
SMOOTH_S = 0.25  # Gaussian σ of the shift along time (no velocity jumps)
GAIN = 1.3  # pelvis shift per metre of COM error (the pelvis carries ~ 3/4 of the COM along)
G_M_S2 = 9.81


def sole_geoms(m: mujoco.MjModel) -> list[list[int]]:
    return [[m.geom(f"{s}_sole{i}_geom").id for i in range(4)] for s in ("l", "r")]


def _body_frames(sim, qpos: np.ndarray, feet_on: np.ndarray | None = None) -> tuple:
    """One kinematics pass: the bodies' COM positions (K, nbody, 3) and, with `feet_on`, the
    planted sole sphere centres per frame (list of (n, 3))."""
    m = sim.mj_model
    d = mujoco.MjData(m)
    soles = sole_geoms(m)
    x = np.empty((len(qpos), m.nbody, 3))
    sup = []
    for k, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        x[k] = d.xipos
        if feet_on is not None:
            pts = [d.geom_xpos[g] for f in range(2) if feet_on[k, f] > 0.5 for g in soles[f]]
            sup.append(np.array(pts).reshape(-1, 3))
    return x, sup


def com_and_support(sim, qpos: np.ndarray, feet_on: np.ndarray, held: np.ndarray):
    """Per frame: whole-body COM (object included where `held`) (K, 3) and the planted sole
    sphere centres (list of (n, 3))."""
    m = sim.mj_model
    obj = int(sim.body_ids["object"])
    hum = np.array([b for b in range(1, m.nbody) if b != obj])
    x, sup = _body_frames(sim, qpos, feet_on)
    com = np.empty((len(qpos), 3))
    w = m.body_mass[hum]
    for k in range(len(qpos)):
        c, total = (w[:, None] * x[k, hum]).sum(0), w.sum()
        if held[k]:
            c, total = c + m.body_mass[obj] * x[k, obj], total + m.body_mass[obj]
        com[k] = c / total
    return com, sup


def _into_sole_box(pts: np.ndarray, p: np.ndarray, yaw: float, margin: float) -> np.ndarray:
    """(2,) world xy move that brings the point p into the box of the sole centres `pts`
    (in the stance frame's axes) shrunk by `margin` (to its middle where the box is narrower)."""
    r = rz(float(yaw))[:2, :2]
    local = pts[:, :2] @ r
    c = p[:2] @ r
    lo, hi = local.min(0) + margin, local.max(0) - margin
    mid = 0.5 * (local.min(0) + local.max(0))
    lo, hi = np.where(lo > hi, mid, lo), np.where(lo > hi, mid, hi)
    return (np.clip(c, lo, hi) - c) @ r.T


def com_offsets(com: np.ndarray, sup: list, yaw: np.ndarray, margin: float) -> np.ndarray:
    """(K, 2) world xy move that brings each COM into its support box shrunk by `margin`
    (the box of the sole centres in the stance frame's axes); 0 where no foot is planted or
    only one is (walking balance is dynamic, not static)."""
    out = np.zeros((len(com), 2))
    for k, pts in enumerate(sup):
        if len(pts) < 8:  # both feet planted
            continue
        out[k] = _into_sole_box(pts, com[k], yaw[k], margin)
    return out


def tl_times(tl, k: int, dt: float) -> np.ndarray:
    return np.arange(k) * dt


def smooth(x: np.ndarray, sigma_frames: float) -> np.ndarray:
    r = int(np.ceil(3 * sigma_frames))
    if r == 0:
        return x
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_frames) ** 2)
    k /= k.sum()
    xp = np.concatenate([np.repeat(x[:1], r, 0), x, np.repeat(x[-1:], r, 0)])
    return np.stack([np.convolve(xp[:, j], k, mode="valid") for j in range(x.shape[1])], 1)


def balance(sim, tl, correct, dt: float, until_s: float | None = None,
            again_s: float | None = None) -> tuple:  # fmt: skip
    """Iterate pelvis shifts until the COM sits inside the shrunk support.

    Args:
      correct: (root_shift (K, 3), root_free (K,)) or (None,) -> (qpos (K, nq), limb error (K,))
        (the drafter's per-frame limb correction; root_free: weight of the pelvis in it).
      until_s: shift only up to this time (default: the release).
      again_s: and again from this time on (the retreat once the freed hands are down).
    Returns: (qpos, limb errors, diagnostics with the COM margin before and after, the
    (root_shift, root_free) of the correction that gave qpos: (None, None) if none was needed)."""
    qpos, err = correct(None)
    last = (None, None)
    t = np.asarray(tl_times(tl, len(qpos), dt))
    held = tl.palms_on > 0.5
    # the handling phases only (up to the release): the retreat's free arms would be dragged
    # through the platform by a pelvis shift
    end = tl.events_s["release"] if until_s is None else min(until_s, tl.events_s["release"])
    active = t <= end
    # ... and the retreat once the hands are down: without it the stance ended with the COM
    # 9.9 cm behind the sole sites (the pelvis sank back 16 cm after the release) and the
    # executed worker rocked on its heels, which slid 7-8 cm/s (BENCHMARKS "The draft's grip is
    # rigid", session 21); from the withdraw keyframe on, an elbow passed its limit by 5.9 deg
    if again_s is not None:
        active |= t >= again_s
    # outside the balanced window the correction may move the pelvis as without the pass (held
    # everywhere, the planted feet skated 1.8 cm/s in the carry); blended over SMOOTH_S
    root_free = 1.0 - smooth(active[:, None].astype(float), SMOOTH_S / dt)[:, 0]
    shift = np.zeros((len(qpos), 3))
    before = None
    for _ in range(ITERS):
        com, sup = com_and_support(sim, qpos, tl.feet_on, held)
        off = com_offsets(com, sup, tl.frame[:, 2], MARGIN_M) * active[:, None]
        worst = float(np.linalg.norm(off, axis=1).max())
        before = worst if before is None else before
        if worst < 0.005:
            break
        shift[:, :2] += GAIN * smooth(off, SMOOTH_S / dt)
        qpos, err = correct(shift, root_free)
        last = (shift.copy(), root_free)
    com, sup = com_and_support(sim, qpos, tl.feet_on, held)
    after = np.linalg.norm(com_offsets(com, sup, tl.frame[:, 2], MARGIN_M), axis=1)
    inside = np.linalg.norm(com_offsets(com, sup, tl.frame[:, 2], 0.0), axis=1)
    diag = {
        "com_margin_target_m": MARGIN_M,
        "com_outside_margin_before_m": before if before is not None else float(after[active].max()),
        "com_outside_margin_after_m": float(after[active].max()),
        "com_outside_support_after_m": float(inside[active].max()),
        # outside the balanced windows (the walk, the release and the withdraw)
        "com_outside_support_retreat_m": float(inside[~active].max(initial=0.0)),
        "pelvis_shift_max_m": float(np.linalg.norm(shift[:, :2], axis=1).max()),
    }
    return qpos, err, diag, last


def zmp(sim, qpos: np.ndarray, held: np.ndarray, dt: float) -> np.ndarray:
    """(K, 2) world xy of the zero-moment point of the worker (plus the object where `held`)
    along a drafted motion: p = Σ m_i (x_i (z̈_i + g) − z_i ẍ_i) / Σ m_i (z̈_i + g) over the
    bodies' centres of mass, their accelerations by central differences of the frames (the
    bodies' rotational inertia is left out). Where p leaves the soles' support no ground force
    can make the motion: the executed feet tip or slide, or the root residual carries it."""
    return _zmp(sim, _body_frames(sim, qpos)[0], held, dt)


def _zmp(sim, x: np.ndarray, held: np.ndarray, dt: float) -> np.ndarray:
    """zmp from the bodies' COM positions x (K, nbody, 3)."""
    m = sim.mj_model
    acc = np.zeros_like(x)
    acc[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
    w = np.broadcast_to(m.body_mass, x.shape[:2]).copy()
    w[:, 0] = 0.0
    w[:, int(sim.body_ids["object"])] *= np.asarray(held, dtype=float)
    fz = w * (acc[..., 2] + G_M_S2)
    num = (fz[..., None] * x[..., :2] - (w * x[..., 2])[..., None] * acc[..., :2]).sum(1)
    return num / fz.sum(1)[:, None]


def outside_support(p: np.ndarray, sup: list, yaw: np.ndarray) -> np.ndarray:
    """(K,) how far each xy point p lies outside the box of its planted sole centres, in the
    stance frame's axes (0 inside; NaN where no foot is planted)."""
    out = np.full(len(p), np.nan)
    for k, pts in enumerate(sup):
        if len(pts):
            out[k] = float(np.linalg.norm(_into_sole_box(pts, p[k], yaw[k], 0.0)))
    return out


def zmp_outside_support(sim, qpos: np.ndarray, feet_on: np.ndarray, held: np.ndarray,
                        yaw: np.ndarray, dt: float) -> np.ndarray:  # fmt: skip
    """(K,) the drafted ZMP's distance outside the planted soles per frame (m; NaN in flight),
    from one kinematics pass."""
    x, sup = _body_frames(sim, qpos, feet_on)
    return outside_support(_zmp(sim, x, held, dt), sup, yaw)
