"""Map a built MjModel onto viser scene nodes and pose them from a qpos frame (like ViserUrdf)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh
import viser

GEOM = mujoco.mjtGeom
FLOOR_HALF_M = (1.8, 1.0)  # a lane's floor tile (half x, half y); MuJoCo's plane is infinite


@dataclass(frozen=True)
class GeomNode:
    """One drawn geom: its MuJoCo id, owning body, scene handle and base colour."""

    geom_id: int
    body_id: int
    handle: viser.SceneNodeHandle
    base_rgb: tuple[int, int, int]


def _name(m: mujoco.MjModel, obj: mujoco.mjtObj, i: int, fallback: str) -> str:
    return mujoco.mj_id2name(m, obj, i) or f"{fallback}{i}"


def _rgb(m: mujoco.MjModel, g: int) -> tuple[int, int, int]:
    r, gr, b, _ = (np.clip(m.geom_rgba[g], 0.0, 1.0) * 255).astype(int)
    return int(r), int(gr), int(b)


class MjSceneAdapter:
    """Scene nodes for every geom of an MjModel under `root` (e.g. /variants/<job>).

    Each body is one frame node `root/body/<name>` whose pose (relative to `root`) is the body's
    world pose xpos/xquat; its geoms are children at their fixed local offsets. World geoms sit
    under `root/world`. `update(qpos)` runs mj_kinematics on the host (no physics step) and moves
    every body inside one `server.atomic()` block, so clients see whole frames only.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        mj_model: mujoco.MjModel,
        root: str,
        *,
        offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        opacity: float | None = None,
        show_world: bool = True,
    ):
        self.server, self.model, self.root = server, mj_model, root.rstrip("/")
        self.data = mujoco.MjData(mj_model)
        self.root_frame = server.scene.add_frame(self.root, show_axes=False, position=offset_m)
        self.body_names = [
            _name(mj_model, mujoco.mjtObj.mjOBJ_BODY, b, "body") for b in range(mj_model.nbody)
        ]
        self.body_frames: dict[int, viser.FrameHandle] = {}
        for b in range(1, mj_model.nbody):
            self.body_frames[b] = server.scene.add_frame(
                f"{self.root}/body/{self.body_names[b]}", show_axes=False
            )
        self.geoms: list[GeomNode] = []
        for g in range(mj_model.ngeom):
            b = int(mj_model.geom_bodyid[g])
            if b == 0 and not show_world:
                continue
            handle = self._add_geom(g, b, opacity)
            if handle is not None:
                self.geoms.append(GeomNode(g, b, handle, _rgb(mj_model, g)))
        self._rgb_now = {n.geom_id: n.base_rgb for n in self.geoms}

    def _parent(self, b: int) -> str:
        return f"{self.root}/world" if b == 0 else f"{self.root}/body/{self.body_names[b]}"

    def _add_geom(self, g: int, b: int, opacity: float | None) -> viser.SceneNodeHandle | None:
        m, scene = self.model, self.server.scene
        name = f"{self._parent(b)}/{_name(m, mujoco.mjtObj.mjOBJ_GEOM, g, 'geom')}"
        kind, size, rgb = int(m.geom_type[g]), m.geom_size[g], _rgb(m, g)
        pose = {"position": tuple(m.geom_pos[g]), "wxyz": tuple(m.geom_quat[g])}
        common = {"color": rgb, "opacity": opacity, **pose}
        if kind == GEOM.mjGEOM_PLANE:
            # A thin tile just below z = 0 stands in for the infinite floor of this lane.
            half = (FLOOR_HALF_M[0], FLOOR_HALF_M[1], 0.005)
            common["position"] = (FLOOR_HALF_M[0] - 0.6, 0.0, -0.005)
            return scene.add_box(name, dimensions=tuple(2 * h for h in half), **common)
        if kind == GEOM.mjGEOM_BOX:
            return scene.add_box(name, dimensions=tuple(2.0 * size), **common)
        if kind == GEOM.mjGEOM_SPHERE:
            return scene.add_icosphere(name, radius=float(size[0]), subdivisions=2, **common)
        if kind == GEOM.mjGEOM_ELLIPSOID:
            return scene.add_icosphere(name, radius=1.0, scale=tuple(size), **common)
        if kind == GEOM.mjGEOM_CAPSULE:
            mesh = trimesh.creation.capsule(height=2.0 * size[1], radius=size[0], count=[12, 12])
        elif kind == GEOM.mjGEOM_CYLINDER:
            mesh = trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=16)
        elif kind == GEOM.mjGEOM_MESH:
            mid = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
            f0, nf = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
            mesh = trimesh.Trimesh(m.mesh_vert[v0 : v0 + nv], m.mesh_face[f0 : f0 + nf])
        else:
            return None  # heightfields / SDF geoms are not drawn
        return scene.add_mesh_simple(
            name,
            np.asarray(mesh.vertices, np.float32),
            np.asarray(mesh.faces, np.uint32),
            flat_shading=False,
            **common,
        )

    def update(self, qpos: np.ndarray) -> None:
        """Place every body from one qpos frame (host kinematics only)."""
        qpos = np.asarray(qpos, dtype=float)
        if qpos.shape != (self.model.nq,):
            raise ValueError(f"qpos: expected shape ({self.model.nq},), got {qpos.shape}")
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        with self.server.atomic():
            for b, frame in self.body_frames.items():
                frame.position = self.data.xpos[b].copy()
                frame.wxyz = self.data.xquat[b].copy()

    def set_body_colors(self, body_rgb: dict[int, tuple[int, int, int]] | None) -> None:
        """Colour each listed body's geoms; bodies not listed (or None) get their base colour.

        Only geoms whose colour changes are sent, so per-frame colouring stays cheap."""
        body_rgb = body_rgb or {}
        for n in self.geoms:
            if n.body_id == 0:
                continue
            rgb = body_rgb.get(n.body_id, n.base_rgb)
            if self._rgb_now[n.geom_id] != rgb:
                n.handle.color = rgb  # type: ignore[attr-defined]
                self._rgb_now[n.geom_id] = rgb

    def set_offset(self, offset_m: tuple[float, float, float]) -> None:
        self.root_frame.position = offset_m

    def set_opacity(self, opacity: float | None) -> None:
        for n in self.geoms:
            n.handle.opacity = opacity  # type: ignore[attr-defined]

    def remove(self) -> None:
        self.root_frame.remove()
