"""Scene from the spec: floor, pick-up surface, platform, obstacles, the free object, contacts."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from core.body.humanoid import SOLE_GEOMS
from core.scene.mesh import convex_pieces, resolve_mesh_path
from core.spec import BoxObstacle, ObjectSpec, SceneSpec, SurfaceSpec

MIN_SLAB_HALF_M = 0.005  # a surface at height 0 is still a thin box
OBJECT_CONDIM = 3
TORSION_CONDIM = 4  # sliding + torsional friction (ExecutionSpec.grip_torsion_m)


@dataclass(frozen=True)
class ContactPair:
    """One explicit contact pair and the friction it uses (and why)."""

    geom1: str
    geom2: str
    friction: float
    friction_source: str
    torsion_m: float = 0.0  # torsional friction (m); > 0 makes the pair condim 4

    @property
    def condim(self) -> int:
        return TORSION_CONDIM if self.torsion_m > 0 else OBJECT_CONDIM


def solid_box_inertia(mass_kg: float, size_m) -> tuple[float, float, float]:
    """Principal moments (kg m^2) of a uniform solid box with edge lengths size_m."""
    a, b, c = size_m
    return (
        mass_kg * (b * b + c * c) / 12,
        mass_kg * (a * a + c * c) / 12,
        mass_kg * (a * a + b * b) / 12,
    )


def _surface(world, name: str, surf: SurfaceSpec, rgba) -> None:
    (x, y), (sx, sy) = surf.position_m, surf.size_m
    hz = max(surf.height_m / 2, MIN_SLAB_HALF_M)
    world.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=(x, y, surf.height_m - hz),
        size=(sx / 2, sy / 2, hz),
        rgba=rgba,
    )


def _yaw_quat(yaw_deg: float) -> tuple[float, float, float, float]:
    h = math.radians(yaw_deg) / 2
    return (math.cos(h), 0.0, 0.0, math.sin(h))


def _obstacles(spec: mujoco.MjSpec, scene: SceneSpec, base_dir: str | Path) -> list[str]:
    names = []
    for i, ob in enumerate(scene.obstacles):
        if isinstance(ob, BoxObstacle):
            spec.worldbody.add_geom(
                name=f"obstacle_{i}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=ob.position_m,
                quat=_yaw_quat(ob.yaw_deg),
                size=tuple(v / 2 for v in ob.size_m),
                rgba=(0.7, 0.3, 0.3, 1),
            )
            names.append(f"obstacle_{i}")
            continue
        path = resolve_mesh_path(ob.mesh, base_dir)
        pieces = convex_pieces(path, ob.scale, f"scene.obstacles.{i}.mesh")
        for k, (verts, faces) in enumerate(pieces):
            mname = f"obstacle_{i}_mesh{k}"
            mesh = spec.add_mesh(name=mname)
            mesh.uservert = verts.ravel()
            mesh.userface = faces.ravel()
            gname = f"obstacle_{i}" if len(pieces) == 1 else f"obstacle_{i}_{k}"
            spec.worldbody.add_geom(
                name=gname,
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=mname,
                pos=ob.position_m,
                rgba=(0.7, 0.3, 0.3, 1),
            )
            names.append(gname)
    return names


HANDLE_GEOMS = ("object_handle_l", "object_handle_r")
HANDLE_THICK_M = 0.02  # a hand-hold's lip: thickness, and its reach in and out of the side face
HANDLE_IN_M, HANDLE_OUT_M = 0.02, 0.03


def handle_across(half_y_m: float, sign: float) -> tuple[float, float]:
    """(centre y, half-extent) of a hand-hold across its side face (object frame; sign -1 for
    the left face): from HANDLE_IN_M inside the face to HANDLE_OUT_M out of it."""
    return sign * (half_y_m + (HANDLE_OUT_M - HANDLE_IN_M) / 2), (HANDLE_IN_M + HANDLE_OUT_M) / 2


def add_scene(
    spec: mujoco.MjSpec,
    scene: SceneSpec,
    obj: ObjectSpec,
    base_dir: str | Path = ".",
    handles: bool = False,
) -> list[str]:
    """Add floor, surfaces, obstacles and the free object; return the obstacle geom names.

    handles: the object has a hand-hold on each side face (task.coupling "good"): a lip
    (HANDLE_GEOMS, part of the object body, massless) that the palm's upper edge pushes up
    against, so the box hangs on the hands rather than on the friction of their squeeze. Built
    at the top rim of the faces; core.model.fit_handles moves each over its palm's grip."""
    world = spec.worldbody
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(20, 20, 0.1), rgba=(0.8, 0.8, 0.8, 1)
    )
    _surface(world, "pickup", scene.pickup, (0.45, 0.55, 0.7, 1))
    _surface(world, "platform", scene.platform, (0.45, 0.7, 0.5, 1))
    names = _obstacles(spec, scene, base_dir)
    body = world.add_body(name="object")
    body.add_freejoint(name="object_root")
    mass_kg = obj.resolved_mass_kg()
    body.explicitinertial = True
    body.mass = mass_kg
    body.ipos = np.zeros(3)
    body.inertia = np.array(solid_box_inertia(mass_kg, obj.size_m))
    body.add_geom(
        name="object_geom",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=tuple(v / 2 for v in obj.size_m),
        rgba=(0.8, 0.6, 0.3, 1),
    )
    if handles:
        hx, hy, hz = (v / 2 for v in obj.size_m)
        for name, sign in zip(HANDLE_GEOMS, (-1.0, 1.0), strict=True):
            y, half_y = handle_across(hy, sign)
            body.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=(hx, half_y, HANDLE_THICK_M / 2),
                pos=(0.0, y, hz - HANDLE_THICK_M / 2),
                rgba=(0.55, 0.35, 0.15, 1),
                mass=0.0,
            )
    return names


def contact_pairs(
    scene: SceneSpec, obj: ObjectSpec, grip_torsion_m: float = 0.0, handles: bool = False
) -> list[ContactPair]:
    """The explicit pairs (self-collision and everything else off).

    Friction rule: a pair takes the coefficient of the spec surface that limits it: body parts
    on the floor use scene.floor_friction; palms on the object and the object on the pick-up
    surface / platform use object.friction; the object on the floor uses the smaller of the two.
    Body–obstacle clearance is a signed-distance penalty in the losses, not a contact.
    `grip_torsion_m` > 0 gives the palm–object pairs torsional friction (condim 4); with
    `handles` each palm also touches its side's hand-hold (as it touches the object)."""
    mu_f, mu_o = scene.floor_friction, obj.friction
    pairs = [ContactPair(g, "floor", mu_f, "scene.floor_friction") for g in SOLE_GEOMS]
    pairs += [
        ContactPair(f"{s}_palm_geom", "object_geom", mu_o, "object.friction", grip_torsion_m)
        for s in "lr"
    ]
    if handles:
        pairs += [
            ContactPair(f"{s}_palm_geom", h, mu_o, "object.friction", grip_torsion_m)
            for s, h in zip("lr", HANDLE_GEOMS, strict=True)
        ]
    pairs += [
        ContactPair("object_geom", "pickup", mu_o, "object.friction"),
        ContactPair("object_geom", "platform", mu_o, "object.friction"),
        ContactPair("object_geom", "floor", min(mu_o, mu_f), "min(object, floor)"),
    ]
    # fall contacts: a falling body must not sink through the floor
    for g in ("pelvis_geom", "torso_geom", "l_shank_geom", "r_shank_geom"):
        pairs.append(ContactPair(g, "floor", mu_f, "scene.floor_friction"))
    pairs += [ContactPair(f"{s}_palm_geom", "floor", mu_f, "scene.floor_friction") for s in "lr"]
    return pairs


def add_contact_pairs(spec: mujoco.MjSpec, pairs: list[ContactPair], solref, solimp) -> None:
    for p in pairs:
        spec.add_pair(
            name=f"{p.geom1}__{p.geom2}",
            geomname1=p.geom1,
            geomname2=p.geom2,
            condim=p.condim,
            friction=[p.friction, p.friction, p.torsion_m or 0.005, 0.0001, 0.0001],
            solref=list(solref),
            solimp=list(solimp),
        )
