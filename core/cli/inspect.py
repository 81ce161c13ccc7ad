"""`exechoi inspect`: build a spec's model and print its facts (optionally a PNG snapshot)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import typer

from core.cli.validate import build_or_exit, err, load_or_exit

GL_BACKENDS = ("egl", "osmesa")


def model_facts(sim) -> dict:
    """JSON-safe facts of a built SimModel."""
    m = sim.mj_model
    return {
        "name": sim.spec.name,
        "body_mass_kg": round(sim.body_mass_kg, 4),
        "stature_m": round(sim.stature_m, 4),
        "segment_mass_kg": {k: round(v, 4) for k, v in sim.segment_mass_kg.items()},
        "object_mass_kg": round(float(m.body("object").mass[0]), 4),
        "nq": int(m.nq),
        "nv": int(m.nv),
        "nu": int(m.nu),
        "torque_limit_nm": {
            n: round(float(v), 2) for n, v in zip(sim.hinge_names, sim.torque_limit, strict=True)
        },
        "residual_limit": [round(float(v), 3) for v in sim.residual_limit],
        "contact_pairs": [
            {"geom1": g1, "geom2": g2, "friction": mu, "friction_source": src}
            for g1, g2, mu, src in sim.contact_pairs
        ],
        "keypoints": list(_keypoints()),
        "settings": sim.settings,
    }


def _keypoints() -> tuple[str, ...]:
    from core.model import KEYPOINTS

    return KEYPOINTS


def _render_png(sim, path: Path) -> str | None:
    """Write a snapshot of the stand pose; returns None or the reason it was skipped."""
    import mujoco

    for backend in (os.environ.get("MUJOCO_GL"), *GL_BACKENDS):
        if not backend:
            continue
        code = _render_in_subprocess(sim, path, backend)
        if code is None:
            return None
        last = code
    return f"no OpenGL backend available ({last}); mujoco {mujoco.__version__}"


def _render_in_subprocess(sim, path: Path, backend: str) -> str | None:
    # MUJOCO_GL is read once at import: each backend is tried in a fresh interpreter
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "model.mjb"
        import mujoco

        mujoco.mj_saveModel(sim.mj_model, str(xml), None)
        qpos = ",".join(repr(float(v)) for v in sim.qpos_stand)
        code = (
            "import mujoco, numpy as np, sys\n"
            f"m = mujoco.MjModel.from_binary_path({str(xml)!r})\n"
            "d = mujoco.MjData(m)\n"
            f"d.qpos[:] = [{qpos}]\n"
            "mujoco.mj_forward(m, d)\n"
            "r = mujoco.Renderer(m, 480, 640)\n"
            "cam = mujoco.MjvCamera(); cam.lookat[:] = (1.1, 0, 0.8); cam.distance = 4.0\n"
            "cam.azimuth = 120; cam.elevation = -15\n"
            "r.update_scene(d, cam)\n"
            "img = r.render()\n"
            "import matplotlib.image as mi\n"
            f"mi.imsave({str(path)!r}, img)\n"
        )
        env = {**os.environ, "MUJOCO_GL": backend}
        if backend == "osmesa":
            env["PYOPENGL_PLATFORM"] = "osmesa"
        res = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
        )
        if res.returncode == 0 and path.is_file():
            return None
        tail = (res.stderr.strip().splitlines() or ["failed"])[-1]
        return f"{backend}: {tail[:120]}"


def inspect(
    spec_path: Path = typer.Argument(..., help="YAML or JSON variant spec"),
    as_json: bool = typer.Option(False, "--json", help="print the facts as JSON"),
    png: Path | None = typer.Option(None, "--png", help="write a PNG snapshot (needs GL)"),
) -> None:
    """Build the spec's humanoid + scene model and print its facts."""
    spec = load_or_exit(spec_path)
    sim = build_or_exit(spec, spec_path)
    facts = model_facts(sim)
    if png is not None:
        skipped = _render_png(sim, png)
        facts["png"] = None if skipped else str(png)
        if skipped:
            err.print(f"--png skipped: {skipped}", markup=False, highlight=False)
    if as_json:
        typer.echo(json.dumps(facts, indent=2))
        return
    _print_text(facts)


def _print_text(f: dict) -> None:
    typer.echo(f"{f['name']}: body {f['body_mass_kg']} kg, stature {f['stature_m']} m")
    typer.echo(f"nq {f['nq']}  nv {f['nv']}  nu {f['nu']}  object {f['object_mass_kg']} kg")
    typer.echo("segments (kg): " + ", ".join(f"{k} {v}" for k, v in f["segment_mass_kg"].items()))
    typer.echo(
        "torque limits (N m): " + ", ".join(f"{k} {v}" for k, v in f["torque_limit_nm"].items())
    )
    typer.echo(f"root residual limits (N, N m): {f['residual_limit']}")
    typer.echo(f"contact pairs ({len(f['contact_pairs'])}):")
    for p in f["contact_pairs"]:
        typer.echo(f"  {p['geom1']} - {p['geom2']}  mu {p['friction']} ({p['friction_source']})")
    typer.echo(f"keypoints: {', '.join(f['keypoints'])}")


def register(app: typer.Typer) -> None:
    app.command()(inspect)
