"""NIOSH geometry from an executed rollout: H, V, D, A at lift onset and at placement.

H: horizontal distance (cm) from the mid-point of the foot sites (l_foot, r_foot, the sole
centres: our stand-in for the mid-ankles, so H reads a few cm short of the manual's) to the
mid-point of the palm sites. V: palm mid-point height above the floor (z = 0). D = |V_dest −
V_origin|. A: angle between the asymmetry line (mid-feet -> mid-hands, horizontal) and the
pelvis heading (the sagittal line of the neutral body), 0..180°.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from core.ergonomics import niosh
from core.ergonomics.posture import heading_frame

MIN_H_FOR_ANGLE_CM = 1.0  # below this the asymmetry direction is undefined: A = 0


def location_at(kp: np.ndarray, root_quat_wxyz: np.ndarray, k: int) -> niosh.Location:
    """H, V, A at frame k from keypoints (N, 4, 3) and the pelvis orientation (N, 4)."""
    feet = kp[k, 0:2].mean(axis=0)
    hands = kp[k, 2:4].mean(axis=0)
    d = (hands - feet)[:2]
    h_cm = float(np.hypot(*d) * 100.0)
    v_cm = float(max(hands[2], 0.0) * 100.0)
    fwd, _ = heading_frame(root_quat_wxyz[k])
    a_deg = 0.0
    if h_cm >= MIN_H_FOR_ANGLE_CM:
        ang = np.arctan2(d[1], d[0]) - np.arctan2(fwd[1], fwd[0])
        a_deg = float(abs(np.degrees(np.arctan2(np.sin(ang), np.cos(ang)))))
    return niosh.Location(h_cm=h_cm, v_cm=v_cm, a_deg=a_deg)


def _end_keys(r: niosh.NioshResult, tag: str) -> dict[str, Any]:
    return {
        f"ergo/niosh_{tag}_h_cm": r.h_cm,
        f"ergo/niosh_{tag}_v_cm": r.v_cm,
        f"ergo/niosh_{tag}_a_deg": r.a_deg,
        f"ergo/niosh_{tag}_hm": r.hm,
        f"ergo/niosh_{tag}_vm": r.vm,
        f"ergo/niosh_{tag}_dm": r.dm,
        f"ergo/niosh_{tag}_am": r.am,
        f"ergo/niosh_{tag}_fm": r.fm,
        f"ergo/niosh_{tag}_cm": r.cm,
        f"ergo/niosh_{tag}_rwl_kg": r.rwl_kg,
        f"ergo/niosh_{tag}_li": r.li,
    }


def _not_applicable(why: str) -> dict[str, Any]:
    return {
        "ergo/niosh_status": f"not applicable: {why}",
        "ergo/niosh_in_range": False,
        "ergo/niosh_reason": why,
        "ergo/niosh_li": None,
        "ergo/niosh_rwl_kg": None,
        "ergo/niosh_risk": "not applicable",
    }


def niosh_scores(spec, kp: np.ndarray, root_quat_wxyz: np.ndarray, contacts, events: dict,
                 load_kg: float) -> dict[str, Any]:  # fmt: skip
    """`ergo/niosh_*` keys; LI and RWL are None (JSON null) whenever they cannot be a number."""
    if "lift" not in spec.task.stages:
        return _not_applicable("the task has no lift stage")
    if "lift_onset" not in events or "placement" not in events:
        return _not_applicable("the rollout has no lift_onset/placement events")
    k0, k1 = int(events["lift_onset"]), int(events["placement"])
    if not (0 <= k0 < len(kp) and 0 <= k1 < len(kp)):
        return _not_applicable(f"event frames {k0}, {k1} outside the rollout (0..{len(kp) - 1})")
    o, d = location_at(kp, root_quat_wxyz, k0), location_at(kp, root_quat_wxyz, k1)
    two_handed, source = True, "assumed"
    if contacts is not None:
        c = np.asarray(contacts)
        two_handed = bool((c[k0, 2:4] > 0.5).all() and (c[k1, 2:4] > 0.5).all())
        source = "contacts"
    t = spec.task
    task = niosh.evaluate_task(
        load_kg, o, d, abs(d.v_cm - o.v_cm), t.frequency_per_min, t.duration_h, t.coupling,
        two_handed=two_handed,
    )  # fmt: skip
    assert task.destination is not None
    g = task.governing
    return {
        "ergo/niosh_status": g.status if task.li is not None else "outside the equation's range",
        "ergo/niosh_in_range": task.li is not None,
        "ergo/niosh_reason": "; ".join(task.reasons),
        "ergo/niosh_li": task.li,
        "ergo/niosh_rwl_kg": g.rwl_kg,
        "ergo/niosh_governing": g.location,
        "ergo/niosh_risk": niosh.risk_band(task.li),
        "ergo/niosh_load_kg": load_kg,
        "ergo/niosh_d_cm": task.origin.d_cm,
        "ergo/niosh_freq_per_min": t.frequency_per_min,
        "ergo/niosh_duration_h": t.duration_h,
        "ergo/niosh_coupling": t.coupling,
        "ergo/niosh_origin_frame": k0,
        "ergo/niosh_dest_frame": k1,
        "ergo/niosh_two_handed_source": source,
        **_end_keys(task.origin, "origin"),
        **_end_keys(task.destination, "dest"),
    }
