"""Helper (not product): draw a few frames of a draft as stick figures (side and top views).

Every capsule/box geom of the humanoid is drawn as a line between its end points from
mujoco.mj_kinematics, the object and scene boxes as outlines. Usage:
  .venv/bin/python bench/draft_frames_png.py [SPEC] --out draft_frames.png [--frames 0 60 ...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _segments(m, d, geoms):
    out = []
    for g in geoms:
        c, r = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
        size = m.geom_size[g]
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            out.append((c - r[:, 2] * size[1], c + r[:, 2] * size[1]))
        elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            ax = int(np.argmax(size))
            out.append((c - r[:, ax] * size[ax], c + r[:, ax] * size[ax]))
    return out


def _box_corners(m, d, g):
    c, r, h = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
    s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    return c + (s * h) @ r.T


def draw(sim, draft, frames, out: Path) -> None:
    m = sim.mj_model
    d = mujoco.MjData(m)
    obj_body = m.body("object").id
    body = [g for g in range(m.ngeom) if 0 < m.geom_bodyid[g] < obj_body]
    boxes = [sim.geom_ids[n] for n in sim.geom_ids if n in ("pickup", "platform", "object_geom")]
    ncol = min(len(frames), 5)
    nrow = 2 * int(np.ceil(len(frames) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 3.0 * nrow), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for n_, k in enumerate(frames):
        col, row0 = n_ % ncol, 2 * (n_ // ncol)
        d.qpos[:] = draft.qpos[k]
        mujoco.mj_kinematics(m, d)
        for row, (i, j, name) in enumerate(((0, 2, "side x-z"), (0, 1, "top x-y"))):
            ax = axes[row0 + row, col]
            ax.set_axis_on()
            for g in boxes:
                p = _box_corners(m, d, g)
                hull = p[:, [i, j]]
                lo, hi = hull.min(0), hull.max(0)
                color = "tab:orange" if g == sim.geom_ids["object_geom"] else "0.6"
                ax.add_patch(plt.Rectangle(lo, *(hi - lo), fill=False, color=color))
            for a, b in _segments(m, d, body):
                ax.plot([a[i], b[i]], [a[j], b[j]], "-", color="tab:blue", lw=2)
            for b, c in (("pelvis", "k"), ("l_shank", "g"), ("r_shank", "r"), ("head", "m")):
                p = d.xpos[m.body(b).id]
                ax.plot(p[i], p[j], "s", color=c, ms=4)
            for n, c in (("l_foot", "g"), ("r_foot", "r"), ("l_palm", "g"), ("r_palm", "r")):
                p = d.site(n).xpos
                ax.plot(p[i], p[j], "o", color=c, ms=3)
            ax.set_aspect("equal")
            ax.set_xlim(0.2, 2.6)
            ax.set_ylim(-0.05, 1.9) if row == 0 else ax.set_ylim(-0.7, 0.7)
            st = np.searchsorted(draft.stage_bounds_s, draft.t_s[k], side="right") - 1
            stage = draft.stage_names[min(st, len(draft.stage_names) - 1)]
            ax.set_title(f"k={k} t={draft.t_s[k]:.1f}s {stage}\n{name}", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=80)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("spec", nargs="?", default=str(ROOT / "examples" / "lift_carry_place.yaml"))
    ap.add_argument("--out", default="draft_frames.png")
    ap.add_argument("--frames", type=int, nargs="*")
    ap.add_argument("--set", nargs="*", default=[], help="dotted.key=yaml_value overrides")
    args = ap.parse_args()
    import yaml

    from core.draft import make_draft
    from core.model import build
    from core.spec import parse_spec

    data = yaml.safe_load(Path(args.spec).read_text())
    for kv in args.set:
        key, val = kv.split("=", 1)
        node = data
        *head, last = key.split(".")
        for h in head:
            node = node[h]
        node[last] = yaml.safe_load(val)
    sim = build(parse_spec(data))
    draft = make_draft(sim)
    if not draft.feasible:
        raise SystemExit(f"infeasible: {draft.reason}")
    frames = args.frames or [0, *[int(v) for v in draft.events.values()], len(draft.t_s) - 1]
    draw(sim, draft, sorted(set(frames)), Path(args.out))
    print(args.out)


if __name__ == "__main__":
    main()
