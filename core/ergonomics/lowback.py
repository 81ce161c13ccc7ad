"""Low-back load at L4/L5: single-equivalent-muscle compression and a shear estimate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

G_M_S2 = 9.81
ERECTOR_ARM_M = 0.05  # erector spinae moment arm at L4/L5 (single equivalent muscle)
ACTION_LIMIT_N = 3400.0  # NIOSH 1981 back compression design limit
MAX_PERMISSIBLE_N = 6400.0  # NIOSH 1981 upper limit
SHEAR_LIMIT_N = 1000.0  # Gallagher & Marras 2012 long-term shear limit (indicative)


@dataclass(frozen=True)
class LowBackLoad:
    """Per-frame L4/L5 moment (N·m), compression and shear (N), shape (N,)."""

    moment_nm: np.ndarray
    compression_n: np.ndarray
    shear_n: np.ndarray


def l4l5_load(lumbar_tau_nm: np.ndarray, trunk_axis: np.ndarray, upper_body_mass_kg: float,
              hand_load_kg: np.ndarray) -> LowBackLoad:  # fmt: skip
    """Compression = |M| / 0.05 m + (upper-body + hand-load) weight along the trunk axis.

    M is the resultant of the three lumbar actuator torques (flex, bend, twist): the muscle
    force that balances it acts along the spine, so it adds to compression but not to shear.
    Shear is the weight's component across the trunk axis (indicative only: the erector
    line of action's own shear and ligament forces are ignored).

    Args:
      lumbar_tau_nm: (N, 3) lumbar actuator torques.
      trunk_axis: (N, 3) unit torso axis in the world (z up).
      upper_body_mass_kg: body mass above L4/L5.
      hand_load_kg: (N,) load carried in the hands.
    """
    m = np.linalg.norm(np.asarray(lumbar_tau_nm, float), axis=-1)
    w = (upper_body_mass_kg + np.asarray(hand_load_kg, float)) * G_M_S2
    cos_t = np.clip(np.asarray(trunk_axis, float)[..., 2], -1.0, 1.0)
    sin_t = np.sqrt(1.0 - cos_t**2)
    return LowBackLoad(m, m / ERECTOR_ARM_M + w * cos_t, w * sin_t)


def summarise(load: LowBackLoad, dt_s: float) -> dict[str, float | int | str]:
    """Peak, peak frame, time above the limits (s) and the time-integrated dose (N·s).

    Frame k's value holds over [t_k, t_k + dt) (the torque is piecewise constant per control
    step), so time above a limit is count · dt and the dose is Σ compression · dt.
    """
    c, s = load.compression_n, load.shear_n
    k = int(np.argmax(c))
    peak = float(c[k])
    band = ("below the action limit" if peak <= ACTION_LIMIT_N
            else "above the action limit" if peak <= MAX_PERMISSIBLE_N
            else "above the maximum permissible limit")  # fmt: skip
    return {
        "ergo/l4l5_moment_peak_nm": float(load.moment_nm.max()),
        "ergo/l4l5_compression_peak_n": peak,
        "ergo/l4l5_compression_peak_frame": k,
        "ergo/l4l5_time_above_al_s": float((c > ACTION_LIMIT_N).sum() * dt_s),
        "ergo/l4l5_time_above_mpl_s": float((c > MAX_PERMISSIBLE_N).sum() * dt_s),
        "ergo/l4l5_dose_n_s": float(c.sum() * dt_s),
        "ergo/l4l5_shear_peak_n": float(s.max()),
        "ergo/l4l5_shear_time_above_limit_s": float((s > SHEAR_LIMIT_N).sum() * dt_s),
        "ergo/l4l5_band": band,
        "ergo/l4l5_action_limit_n": ACTION_LIMIT_N,
        "ergo/l4l5_max_permissible_n": MAX_PERMISSIBLE_N,
        "ergo/l4l5_muscle_arm_m": ERECTOR_ARM_M,
    }
