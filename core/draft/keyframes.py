"""Keyframe IK problems for the lift-carry-place stages (targets, priors, technique)."""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import mujoco
import numpy as np

from core.draft.facts import BodyFacts, SceneBox
from core.draft.fk import FkParams, FkTree
from core.draft.frames import point_to_local, rot_to_local
from core.draft.ik import MAX_OBSTACLES, N_X, IkGeometry, IkProblem, geom_points, solve_ik

IK_ITERS = 40
FOOT_POS_W, FOOT_ROT_W = 30000.0, 1000.0
PALM_POS_W, PALM_ROT_W = 30000.0, 300.0
# the held palms' roll about their normals, as a share of the normals' weight. It was 0.1 (the
# wrists lack forearm pronation): the straight-armed hold then rolled the hands 65 deg against
# the box at the 1.40 m platform, and the executed box turned with them (BENCHMARKS "Why the
# high platform's box turns in the hands"); the grasp now takes the roll the place needs
# (solve_keys._grasp), so the hold can keep it
PALM_ROLL_SHARE = 0.3
CLEAR_MARGIN_M, CLEAR_W = 0.015, 3000.0
LIMIT_MARGIN_RAD = 0.06  # keyframes keep off the joint limits: slack for the per-frame correction

# posture priors (target rad, weight) for the lift keyframes by technique
TECHNIQUE_PRIOR = {
    "squat": {"lumbar_flex": (0.1, 3.0), "knee_flex": (1.4, 0.5), "torso_up": 3.0},
    "stoop": {"lumbar_flex": (0.9, 0.02), "knee_flex": (0.15, 3.0), "torso_up": 0.0},
    "free": {"lumbar_flex": (0.45, 0.3), "knee_flex": (0.8, 0.3), "torso_up": 0.2},
}
UPRIGHT_PRIOR = {"lumbar_flex": (0.05, 2.0), "knee_flex": (0.1, 0.3), "torso_up": 2.0}


def x_from_qpos(sim, q: np.ndarray) -> np.ndarray:
    rv = np.zeros(3)
    mujoco.mju_quat2Vel(rv, q[3:7], 1.0)
    return np.concatenate([q[0:3], rv, q[sim.hinge_qpos_adr]])


def qpos_from_x(sim, x: np.ndarray, base: np.ndarray) -> np.ndarray:
    q = base.copy()
    q[0:3] = x[0:3]
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, x[3:6] / max(np.linalg.norm(x[3:6]), 1e-12),
                              np.linalg.norm(x[3:6]))  # fmt: skip
    q[3:7] = quat
    q[sim.hinge_qpos_adr] = x[6:]
    return q


def hinge_ranges_rad(sim) -> np.ndarray:
    """(29, 2) hinge limits (rad) from the model's jnt_range."""
    m = sim.mj_model
    return m.jnt_range[[m.joint(n).id for n in sim.hinge_names]].astype(float)


def ik_geometry(sim, facts: BodyFacts) -> IkGeometry:
    m = sim.mj_model
    pts, rad = zip(*(geom_points(m, g) for g in facts.humanoid_geoms), strict=True)
    return IkGeometry(
        geom_id=jnp.asarray(facts.humanoid_geoms),
        local_pts=jnp.asarray(np.array(pts), jnp.float32),
        radius=jnp.asarray(rad, jnp.float32),
        site_id=jnp.asarray(sim.keypoint_site_ids),
        body_mass=jnp.asarray(facts.humanoid_mass_kg, jnp.float32),
        torso_body=jnp.asarray(sim.body_ids["torso"]),
        pelvis_body=jnp.asarray(sim.body_ids["pelvis"]),
        hinge_qadr=jnp.asarray(sim.hinge_qpos_adr),
        qpos_base=jnp.asarray(sim.qpos_stand, jnp.float32),
    )


@dataclass
class Keyframer:
    """Holds the compiled-once solver inputs of one variant and builds keyframe problems."""

    sim: object
    facts: BodyFacts
    boxes: list[SceneBox]
    geo: IkGeometry
    technique: str
    tree: FkTree
    fkp: FkParams

    def hinge(self, name: str) -> int:
        return self.sim.hinge_names.index(name)

    def _geom_names(self) -> list[str]:
        return [mujoco.mj_id2name(self.sim.mj_model, mujoco.mjtObj.mjOBJ_GEOM, g)
                for g in self.facts.humanoid_geoms]  # fmt: skip

    def base(self, frame: np.ndarray, obj_pos, obj_rot, obj_half, prior: dict) -> dict:
        """Problem arrays in the stance `frame` (targets must be given local to it) with feet,
        palms and COM terms off; obstacles = scene + object (world poses, moved here)."""
        n_g = len(self.facts.humanoid_geoms)
        names = self._geom_names()
        k = MAX_OBSTACLES
        center, rot, half = np.zeros((k, 3)), np.tile(np.eye(3), (k, 1, 1)), np.zeros((k, 3))
        mask = np.zeros((n_g, k))
        boxes = [*self.boxes[: k - 1]]
        for i, b in enumerate(boxes):
            center[i], rot[i], half[i] = (
                point_to_local(frame, b.center),
                rot_to_local(frame, b.rot),
                b.half,
            )
            mask[:, i] = 1.0
        io = len(boxes)  # the object: everything but hands and forearms keeps clear of it
        center[io], half[io] = point_to_local(frame, obj_pos), obj_half
        rot[io] = rot_to_local(frame, obj_rot)
        mask[:, io] = [0.0 if ("palm" in n or "forearm" in n) else 1.0 for n in names]
        foot_bodies = {self.sim.body_ids["l_foot"], self.sim.body_ids["r_foot"]}
        body_of = self.sim.mj_model.geom_bodyid
        on_foot = [body_of[g] in foot_bodies for g in self.facts.humanoid_geoms]
        floor = np.array([0.0 if f else 1.0 for f in on_foot])  # soles stand on the floor
        rng = hinge_ranges_rad(self.sim)
        margin = np.minimum(LIMIT_MARGIN_RAD, 0.25 * (rng[:, 1] - rng[:, 0]))
        lo = np.concatenate([[-10, -10, 0.2, -np.pi, -np.pi, -np.pi], rng[:, 0] + margin])
        hi = np.concatenate([[10, 10, 2.5, np.pi, np.pi, np.pi], rng[:, 1] - margin])
        post_t, post_w = np.zeros(29), np.full(29, 0.02)
        for j, nm in enumerate(self.sim.hinge_names):
            if any(s in nm for s in ("bend", "twist", "abd", "_rot", "inv", "dev")):
                post_w[j] = 0.3
        for key, (tv, wv) in ((k_, v) for k_, v in prior.items() if k_ != "torso_up"):
            for j, nm in enumerate(self.sim.hinge_names):
                if nm.endswith(key):
                    post_t[j], post_w[j] = tv, wv
        return dict(
            pos_target=np.zeros((4, 3)), pos_w=np.zeros(4),
            rot_target=np.tile(np.eye(3), (4, 1, 1)), rot_w=np.zeros((4, 3)),
            com_target=np.zeros(2), com_tol=np.array(0.09), com_w=np.array(0.0),
            load_mass=np.array(0.0), posture_target=post_t, posture_w=post_w,
            torso_up_w=np.array(prior["torso_up"]), pelvis_rot_target=np.eye(3),
            pelvis_rot_w=np.array([0.0, 3.0, 0.0]), obs_center=center, obs_rot=rot,
            obs_half=half, obs_mask=mask, floor_mask=floor, clear_margin=np.array(CLEAR_MARGIN_M),
            clear_w=np.array(CLEAR_W), lo=lo, hi=hi,
        )  # fmt: skip

    @staticmethod
    def set_feet(pb: dict, feet_pos: np.ndarray, feet_rot: np.ndarray) -> None:
        pb["pos_target"][0:2], pb["pos_w"][0:2] = feet_pos, FOOT_POS_W
        pb["rot_target"][0:2], pb["rot_w"][0:2] = feet_rot, FOOT_ROT_W
        pb["com_target"] = feet_pos[:, :2].mean(0)
        pb["com_w"] = np.array(300.0)

    @staticmethod
    def set_palms(pb: dict, palm_pos, palm_rot, full_rot: bool, load_kg: float,
                  roll_share: float = PALM_ROLL_SHARE) -> None:  # fmt: skip
        pb["pos_target"][2:4], pb["pos_w"][2:4] = palm_pos, PALM_POS_W
        pb["rot_target"][2:4] = palm_rot
        # the palm normal; holding the box (full_rot) also the roll about it, at roll_share of
        # the normal's weight (the box turns in the hands by what the roll misses)
        pb["rot_w"][2:4] = [roll_share * PALM_ROT_W if full_rot else 0.0, 0.0, PALM_ROT_W]
        if full_rot is None:  # free hands (withdrawn after release): position only
            pb["rot_w"][2:4] = 0.0
        pb["load_mass"] = np.array(load_kg)

    def solve(self, pb: dict, x0: np.ndarray) -> tuple[np.ndarray, dict]:
        prob = IkProblem(**{k: jnp.asarray(v, jnp.float32) for k, v in pb.items()})
        x, terms = solve_ik(self.tree, self.fkp, self.geo, prob, jnp.asarray(x0, jnp.float32),
                            n_iter=IK_ITERS)  # fmt: skip
        assert x.shape == (N_X,)
        return np.asarray(x, float), {k: np.asarray(v) for k, v in terms.items()}
