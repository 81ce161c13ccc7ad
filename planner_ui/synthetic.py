"""Rollout arrays made from a real model's kinematics (no physics), for tests and demos."""

from __future__ import annotations

from typing import Any

import numpy as np


def sway_rollout(sim: Any, frames: int, *, amplitude_rad: float = 0.5) -> dict[str, np.ndarray]:
    """qpos_stand with the trunk, elbows and knees moving smoothly, the box carried forward.

    Shapes follow core.runner's rollout.npz: qpos (T+1, nq), tau (T, nu)."""
    names = list(sim.hinge_names)
    t = np.linspace(0.0, 1.0, frames)
    q = np.repeat(np.asarray(sim.qpos_stand, float)[None], frames, axis=0)
    s = np.sin(np.pi * t)
    for j, gain in (("lumbar_flex", 0.6), ("l_elbow_flex", 1.0), ("r_elbow_flex", 1.0),
                    ("l_knee_flex", 0.8), ("r_knee_flex", 0.8), ("l_hip_flex", 0.5),
                    ("r_hip_flex", 0.5)):  # fmt: skip
        q[:, sim.hinge_qpos_adr[names.index(j)]] = gain * amplitude_rad * s
    a = int(sim.object_qpos_adr)
    q[:, a] += 0.4 * t
    q[:, a + 2] += 0.2 * s
    nu = sim.mj_model.nu
    tau = np.zeros((frames - 1, nu))
    tau[:, : len(names)] = 0.3 * np.asarray(sim.torque_limit)[None] * s[1:, None]
    return {"qpos": q, "tau": tau, "qvel": np.gradient(q[:, : sim.mj_model.nv], axis=0) * 0.0}
