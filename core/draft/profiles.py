"""Time profiles for drafting: minimum-jerk segments, quintic via-point splines, blending α(·)."""

from __future__ import annotations

import numpy as np


def minjerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress 10s³ − 15s⁴ + 6s⁵ on s ∈ [0, 1] (clamped outside)."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def alpha(s: np.ndarray) -> np.ndarray:
    """Blending weight α(s): the same quintic smoothstep (α, α', α'' continuous at 0 and 1)."""
    return minjerk(s)


def quintic_hermite(
    t: np.ndarray,
    t0: float,
    t1: float,
    p0: np.ndarray,
    p1: np.ndarray,
    v0: np.ndarray,
    v1: np.ndarray,
) -> np.ndarray:
    """Minimum-jerk (quintic) segment with given end positions and velocities, zero end
    accelerations. Shapes: t (K,), p*/v* (D,) -> (K, D). Holds the end values outside."""
    h = max(t1 - t0, 1e-9)
    s = np.clip((np.asarray(t, float) - t0) / h, 0.0, 1.0)[:, None]
    s2, s3, s4, s5 = s**2, s**3, s**4, s**5
    h00 = 1 - 10 * s3 + 15 * s4 - 6 * s5
    h01 = 10 * s3 - 15 * s4 + 6 * s5
    h10 = s - 6 * s3 + 8 * s4 - 3 * s5
    h11 = -4 * s3 + 7 * s4 - 3 * s5
    del s2
    return h00 * p0 + h01 * p1 + h * (h10 * v0 + h11 * v1)


def via_spline(t: np.ndarray, knots_t: np.ndarray, knots_p: np.ndarray) -> np.ndarray:
    """Piecewise minimum-jerk interpolation through keyframes: quintic segments, Catmull-Rom
    velocities at interior knots, zero velocity at the first and last knot; values are held
    before the first and after the last knot. knots_t (K,), knots_p (K, D) -> (len(t), D)."""
    t = np.asarray(t, float)
    kt = np.asarray(knots_t, float)
    kp = np.asarray(knots_p, float)
    n = len(kt)
    vel = np.zeros_like(kp)
    for i in range(1, n - 1):
        vel[i] = (kp[i + 1] - kp[i - 1]) / max(kt[i + 1] - kt[i - 1], 1e-9)
        # no overshoot where the path turns back (keeps via points as local extrema)
        turn = (kp[i + 1] - kp[i]) * (kp[i] - kp[i - 1]) <= 0
        vel[i][turn] = 0.0
    out = np.repeat(kp[:1], len(t), axis=0)
    for i in range(n - 1):
        sel = t >= kt[i]
        if not np.any(sel):
            continue
        out[sel] = quintic_hermite(t[sel], kt[i], kt[i + 1], kp[i], kp[i + 1], vel[i], vel[i + 1])
    return out


def ramp_profile(t: np.ndarray, t0: float, t1: float, dist: float, ramp_s: float) -> np.ndarray:
    """Progress along a straight walk of length `dist` on [t0, t1]: cruise speed with
    quintic-smoothstep speed ramps of `ramp_s` at both ends (C² position, zero end speed)."""
    dur = t1 - t0
    ramp_s = min(ramp_s, dur / 2)
    v_cruise = dist / max(dur - ramp_s, 1e-9)
    tau = np.clip(np.asarray(t, float) - t0, 0.0, dur)

    def ramp_int(x: np.ndarray) -> np.ndarray:
        # ∫_0^x α(u/ramp) du, α(s)=10s³−15s⁴+6s⁵ -> ramp·(2.5s⁴ − 3s⁵ + s⁶)
        s = np.clip(x / ramp_s, 0, 1)
        full = np.maximum(x - ramp_s, 0.0)
        return ramp_s * (2.5 * s**4 - 3 * s**5 + s**6) + full

    up = ramp_int(tau)
    down = ramp_int(np.maximum(tau - (dur - ramp_s), 0.0))
    return v_cruise * (up - down)


def blend_weights(t: np.ndarray, bounds: np.ndarray, window_s: np.ndarray) -> np.ndarray:
    """Partition-of-unity stage weights W (len(t), N): W_i = α_i − α_{i+1}, where α_i rises
    from 0 to 1 over the overlap window centred on stage i's start (Alg. 1, line 6)."""
    n = len(bounds) - 1
    t = np.asarray(t, float)
    a = np.ones((len(t), n + 1))
    a[:, n] = 0.0
    for i in range(1, n):
        w = max(float(window_s[i - 1]), 1e-9)
        a[:, i] = alpha((t - (bounds[i] - w / 2)) / w)
    return a[:, :n] - a[:, 1:]
