"""Geometric checks on a validated spec that decide whether its scene can be built."""

from __future__ import annotations

import math
from pathlib import Path

from core.scene.errors import BuildError
from core.scene.mesh import mesh_bounds, resolve_mesh_path
from core.spec import BoxObstacle, SurfaceSpec, VariantSpec

# The worker starts at the origin facing +x; this disc (m) around it must be free.
START_CLEAR_RADIUS_M = 0.30


def _obstacle_extent(ob, field: str, base_dir) -> tuple[tuple[float, float, float, float], float]:
    """(footprint rectangle, lowest z) of a box or mesh obstacle."""
    if isinstance(ob, BoxObstacle):
        return _box_xy_rect(ob), ob.position_m[2] - ob.size_m[2] / 2
    lo, hi = mesh_bounds(resolve_mesh_path(ob.mesh, base_dir), ob.scale, f"{field}.mesh")
    (x, y, z) = ob.position_m
    return (x + lo[0], x + hi[0], y + lo[1], y + hi[1]), z + lo[2]


def _box_xy_rect(ob: BoxObstacle) -> tuple[float, float, float, float]:
    """Axis-aligned bounding rectangle of a (yawed) box obstacle's footprint."""
    (x, y, _), (sx, sy, _) = ob.position_m, ob.size_m
    c, s = abs(math.cos(math.radians(ob.yaw_deg))), abs(math.sin(math.radians(ob.yaw_deg)))
    hx, hy = 0.5 * (c * sx + s * sy), 0.5 * (s * sx + c * sy)
    return x - hx, x + hx, y - hy, y + hy


def _overlap(a, b) -> bool:
    return a[0] < b[1] and b[0] < a[1] and a[2] < b[3] and b[2] < a[3]


def _surface_vs_obstacles(
    field: str, surf: SurfaceSpec, spec: VariantSpec, extents, problems: list[str]
) -> None:
    top_m = surf.height_m + spec.object.size_m[2]  # the surface plus the box resting on it
    for i, (rect, z0) in enumerate(extents):
        # an obstacle overlapping the footprint below the top of the resting box intersects
        # the surface or the box standing on it
        if _overlap(surf.rect(), rect) and z0 < top_m:
            problems.append(
                f"scene.{field}: intersects scene.obstacles.{i} (obstacle footprint "
                f"{_fmt(rect)} overlaps the surface footprint {_fmt(surf.rect())} "
                f"below {top_m:.2f} m, the top of the box resting there); move one of them"
            )


def _fmt(r) -> str:
    return f"x {r[0]:.2f}..{r[1]:.2f} m, y {r[2]:.2f}..{r[3]:.2f} m"


def _object_fits(field: str, surf: SurfaceSpec, spec: VariantSpec, problems: list[str]) -> None:
    sx, sy, _ = spec.object.size_m
    fx, fy = surf.size_m
    if sx > fx or sy > fy:
        problems.append(
            f"object.size_m: the {sx:.2f} x {sy:.2f} m box does not fit on scene.{field} "
            f"({fx:.2f} x {fy:.2f} m); the box footprint must be <= the surface footprint"
        )


def _start_clear(spec: VariantSpec, extents, problems: list[str]) -> None:
    r = START_CLEAR_RADIUS_M
    start = (-r, r, -r, r)
    for field in ("pickup", "platform"):
        surf = getattr(spec.scene, field)
        if _overlap(start, surf.rect()):
            problems.append(
                f"scene.{field}.position_m: the surface footprint {_fmt(surf.rect())} covers "
                f"the worker's start area (within {r:.2f} m of the origin)"
            )
    for i, (rect, _) in enumerate(extents):
        if _overlap(start, rect):
            problems.append(
                f"scene.obstacles.{i}.position_m: the obstacle covers the worker's start area "
                f"(within {r:.2f} m of the origin)"
            )


def check_buildable(spec: VariantSpec, base_dir: str | Path = ".") -> None:
    """Raise BuildError listing every geometric contradiction in the spec."""
    problems: list[str] = []
    extents = [
        _obstacle_extent(ob, f"scene.obstacles.{i}", base_dir)
        for i, ob in enumerate(spec.scene.obstacles)
    ]
    for field in ("pickup", "platform"):
        surf = getattr(spec.scene, field)
        _surface_vs_obstacles(field, surf, spec, extents, problems)
        _object_fits(field, surf, spec, problems)
    _start_clear(spec, extents, problems)
    if problems:
        raise BuildError(problems)
