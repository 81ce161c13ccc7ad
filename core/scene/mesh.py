"""Mesh obstacles: load with trimesh and split into convex pieces MuJoCo/MJX can collide."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from core.scene.errors import BuildError

MAX_PIECES = 16  # convex pieces per mesh obstacle (MJX cost grows with every mesh)
MAX_PIECE_VERTS = 64  # MJX convex meshes should stay small


def _fewer_vertices(hull: trimesh.Trimesh) -> trimesh.Trimesh:
    """Hull of a vertex subsample (farthest-point order) when a hull has too many vertices;
    MJX collides convex meshes by their vertices, and its cost grows with their number."""
    v = np.asarray(hull.vertices)
    keep = [int(np.argmax(np.linalg.norm(v - v.mean(0), axis=1)))]
    dist = np.linalg.norm(v - v[keep[0]], axis=1)
    while len(keep) < MAX_PIECE_VERTS:
        keep.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(v - v[keep[-1]], axis=1))
    return trimesh.Trimesh(v[keep]).convex_hull


def resolve_mesh_path(mesh: str, base_dir: str | Path) -> Path:
    p = Path(mesh)
    return p if p.is_absolute() else Path(base_dir) / p


def _load(path: Path, scale: float, field: str) -> trimesh.Trimesh:
    try:
        loaded = trimesh.load(str(path), force="mesh")
    except Exception as exc:  # trimesh raises many types for bad files
        raise BuildError([f"{field}: cannot load mesh {path}: {exc}"]) from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.vertices) < 4:
        raise BuildError([f"{field}: mesh {path} has no triangles"])
    loaded.apply_scale(scale)
    return loaded


def mesh_bounds(path: Path, scale: float, field: str) -> tuple[np.ndarray, np.ndarray]:
    """(min xyz, max xyz) of the scaled mesh in its own frame (m)."""
    b = _load(path, scale, field).bounds
    return np.asarray(b[0]), np.asarray(b[1])


def convex_pieces(path: Path, scale: float, field: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(vertices (V,3), faces (F,3)) of the convex hulls of the mesh's connected parts.

    A non-convex connected part is replaced by its convex hull (conservative for clearance);
    raises BuildError naming `field` when the file cannot be read or has no volume."""
    loaded = _load(path, scale, field)
    parts = loaded.split(only_watertight=False) or [loaded]
    if len(parts) > MAX_PIECES:
        parts = sorted(parts, key=lambda m: -m.convex_hull.volume)[:MAX_PIECES]
    pieces = []
    for part in parts:
        try:
            hull = part.convex_hull
        except Exception:  # degenerate (flat) part: qhull fails
            continue
        if hull.volume <= 1e-9:
            continue
        if len(hull.vertices) > MAX_PIECE_VERTS:
            hull = _fewer_vertices(hull)
        pieces.append((np.asarray(hull.vertices, float), np.asarray(hull.faces, np.int32)))
    if not pieces:
        raise BuildError([f"{field}: mesh {path} has no convex part with volume"])
    return pieces
