"""Host conversion of rollout frames into the metrics' RolloutFacts and the Result arrays."""

from __future__ import annotations

from typing import Any

import numpy as np

from core.execute.layout import N_HINGE, Layout
from core.metrics import RolloutFacts
from core.model import KEYPOINTS


def _np(frames: dict[str, Any]) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in frames.items()}


def joint_limit_excess_deg(qpos: np.ndarray, lay: Layout, jnt_range: np.ndarray) -> np.ndarray:
    """(T,) largest excursion (deg) of any hinge beyond its range per frame (0 inside)."""
    q = qpos[:, np.asarray(lay.hinge_qpos_adr)]
    over = np.maximum(q - jnt_range[None, :, 1], jnt_range[None, :, 0] - q)
    return np.degrees(np.maximum(over, 0.0).max(axis=-1))


def rollout_facts(
    sim: Any,
    lay: Layout,
    draft: Any,
    frames: dict[str, Any],
    *,
    tau: np.ndarray,
    power_pos_w: np.ndarray,
) -> RolloutFacts:
    """RolloutFacts of frames 0..H. tau (H, nu) applied torques, power_pos_w (H,)."""
    f = _np(frames)
    spec = sim.spec
    dt = float(spec.execution.dt_s)
    oa = lay.object_qpos_adr
    size = tuple(float(s) for s in spec.object.size_m)
    rest_z = min(spec.scene.pickup.height_m, spec.scene.platform.height_m) + size[2] / 2
    mj = sim.mj_model
    hinge_jnt = [mj.dof_jntid[a] for a in sim.hinge_dof_adr]
    bounds = np.round(np.asarray(draft.stage_bounds_s) / dt).astype(int)
    return RolloutFacts(
        dt_s=dt,
        finite=f["finite"].astype(bool),
        pelvis_z_m=f["qpos"][:, 2],
        draft_pelvis_z_m=np.asarray(draft.qpos)[:, 2],
        nonfoot_floor_contact=f["nonfoot_floor"] > 0.5,
        object_floor_contact=f["object_floor"] > 0.5,
        object_pose=f["qpos"][:, oa : oa + 7],
        object_size_m=size,  # type: ignore[arg-type]
        object_rest_z_m=float(rest_z),
        goal_pos=np.asarray(draft.goal_pos, float),
        goal_quat=np.asarray(draft.goal_quat, float),
        contact_dist_m=f["contact_dist"],
        keypoint_pos_m=f["keypoint_pos"],
        keypoint_normal=f["keypoint_mat"][..., :, 2],
        keypoint_on_object=np.asarray(lay.keypoint_on_object, bool),
        keypoint_gap_m=f["keypoint_gap"],
        keypoint_contact_dist_m=f["keypoint_contact_dist"],
        schedule=np.asarray(draft.contacts, float),
        power_pos_w=np.asarray(power_pos_w, float),
        residual=np.asarray(tau, float)[:, N_HINGE:],
        joint_limit_excess_deg=joint_limit_excess_deg(f["qpos"], lay, mj.jnt_range[hinge_jnt]),
        residual_bound_bw=float(spec.execution.residual_bound_bw),
        body_weight_n=float(sim.body_mass_kg * 9.81),
        platform_top_z_m=float(spec.scene.platform.height_m),
        events={k: int(v) for k, v in dict(draft.events).items()},
        stage_bound_frames=bounds,
        keypoint_names=tuple(KEYPOINTS),
        keypoint_contact_pos_m=f.get("keypoint_contact_pos"),
        keypoint_rot=f["keypoint_mat"],
    )


def score_frames(
    sim: Any,
    lay: Layout,
    draft: Any,
    frames: dict[str, Any],
    *,
    tau: np.ndarray | None = None,
    power_pos_w: np.ndarray | None = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """core.metrics.compute_metrics of one rollout's frames (device or host; a "net" entry is
    ignored). tau / power_pos_w default to the ones the frames hold (a τ̄_ff + PD or nets
    rollout: frames["tau"][1:], frames["power_pos_w"][1:])."""
    from core.metrics import compute_metrics

    f = _np({k: v for k, v in frames.items() if k != "net"})
    tau = f["tau"][1:] if tau is None else np.asarray(tau)
    power = f["power_pos_w"][1:] if power_pos_w is None else np.asarray(power_pos_w)
    return compute_metrics(rollout_facts(sim, lay, draft, f, tau=tau, power_pos_w=power))


# the metrics each judged iterate records beside its class (history "metrics")
ITERATE_METRICS = (
    "phys/end_frame",
    "phys/object_goal_error_m",
    "phys/object_goal_error_deg",
    "phys/penetration_max_cm",
    "phys/slip_peak_cm_s",
    "phys/work_kj",
    "phys/root_residual_peak_bw",
)


def judgement(metrics: dict[str, Any]) -> dict[str, Any]:
    """{"outcome": failure class ('none' for a success), "metrics": ITERATE_METRICS (short
    names, JSON floats)} of one rollout's compute_metrics."""
    short = {k.removeprefix("phys/"): float(metrics[k]) for k in ITERATE_METRICS}
    short["end_frame"] = int(short["end_frame"])
    return {"outcome": str(metrics["phys/failure_class"]), "metrics": short}


def judge_for(sim: Any, lay: Layout, draft: Any) -> Any:
    """frames → judgement(...) of that rollout (its class and headline metrics, score_frames).
    engine.optimise and the batched path rank iterates by the class (engine.SELECTION_RULE)
    and record both per iteration."""

    def judge(frames: dict[str, Any]) -> dict[str, Any]:
        return judgement(score_frames(sim, lay, draft, frames)[0])

    return judge


def result_arrays(lay: Layout, frames: dict[str, Any], tau: np.ndarray) -> dict[str, np.ndarray]:
    """The Result's arrays (INTERFACES): qpos, qvel, tau, object_pose, keypoint_pos, forces."""
    f = _np(frames)
    oa = lay.object_qpos_adr
    return {
        "qpos": f["qpos"],
        "qvel": f["qvel"],
        "tau": np.asarray(tau),
        "object_pose": f["qpos"][:, oa : oa + 7],
        "keypoint_pos": f["keypoint_pos"],
        "keypoint_gap": f["keypoint_gap"],
        "contact_force": f["contact_force"],
        "contact_dist": f["contact_dist"],
        "pelvis_z": f["qpos"][:, 2],
    }
