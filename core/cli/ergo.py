"""`exechoi ergo niosh|reba|rula`: the ergonomics calculators, for checking a number by hand."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import typer
from pydantic import ValidationError

from core.ergonomics import niosh, reba, rula
from core.ergonomics.angles import PostureInput, from_inputs
from core.ergonomics.inputs import NioshJobInput, NioshTaskInput

ergo_app = typer.Typer(help="Ergonomics calculators (NIOSH lifting equation, REBA, RULA).",
                       no_args_is_help=True)  # fmt: skip

# option -> (low, high, unit): the calculator's accepted input ranges.
RANGES = {
    "--load-kg": (0.0, 100.0, "kg"),
    "--h-cm": (0.0, 200.0, "cm"),
    "--v-cm": (0.0, 300.0, "cm"),
    "--d-cm": (0.0, 300.0, "cm"),
    "--a-deg": (0.0, 180.0, "deg"),
    "--freq-per-min": (0.0, 60.0, "lifts/min"),
    "--duration-h": (0.0, 8.0, "h"),
    "--h-dest-cm": (0.0, 200.0, "cm"),
    "--v-dest-cm": (0.0, 300.0, "cm"),
    "--a-dest-deg": (0.0, 180.0, "deg"),
}


def _fail(lines: list[str]) -> None:
    for line in lines:
        typer.echo(line, err=True)
    raise typer.Exit(2)


def _parse(opt: str, raw: str | None, problems: list[str], required: bool = True):
    """Parse a numeric option in its range, or record one problem line naming it."""
    lo, hi, unit = RANGES[opt]
    if raw is None:
        if required:
            problems.append(f"{opt}: required; allowed range {lo:g}..{hi:g} {unit}")
        return None
    try:
        v = float(raw)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and lo <= v <= hi) or (opt == "--load-kg" and v == 0):
        low = f"> {lo:g}" if opt == "--load-kg" else f"{lo:g}"
        problems.append(f"{opt}: got {raw!r}; allowed range {low}..{hi:g} {unit}")
        return None
    return v


def _niosh_text(task: niosh.TaskResult) -> str:
    lines = []
    for r in (task.origin, task.destination):
        if r is None:
            continue
        m = f"HM {r.hm:.3f} VM {r.vm:.3f} DM {r.dm:.3f} AM {r.am:.3f} FM {r.fm:.3f} CM {r.cm:.2f}"
        val = f"RWL {r.rwl_kg:.2f} kg  LI {r.li:.2f}" if r.li is not None else r.status
        lines.append(f"{r.location:<12} H {r.h_cm:g} V {r.v_cm:g} A {r.a_deg:g}  {m}  {val}")
    g = task.governing
    li_s = f"{task.li:.2f}" if task.li is not None else "none"
    lines.append(f"task LI: {li_s} "
                 f"({niosh.risk_band(task.li)}; governing: {g.location})")  # fmt: skip
    lines += [f"  reason: {r}" for r in task.reasons]
    return "\n".join(lines)


def _end_json(r: niosh.NioshResult | None) -> dict | None:
    if r is None:
        return None
    d = {k: getattr(r, k) for k in r.__dataclass_fields__ if k != "reasons"}
    return d | {"reasons": list(r.reasons), "status": r.status}


@ergo_app.command("niosh")
def niosh_cmd(
    load_kg: str = typer.Option(None, "--load-kg", metavar="FLOAT", help="load (kg)"),
    h_cm: str = typer.Option(None, "--h-cm", metavar="FLOAT", help="horizontal distance (cm)"),
    v_cm: str = typer.Option(None, "--v-cm", metavar="FLOAT", help="origin hand height (cm)"),
    d_cm: str = typer.Option(None, "--d-cm", metavar="FLOAT",
                             help="vertical travel (cm); default |v-dest - v|"),
    a_deg: str = typer.Option(None, "--a-deg", metavar="FLOAT", help="asymmetry angle (deg)"),
    freq: str = typer.Option(None, "--freq-per-min", metavar="FLOAT", help="lifts per minute"),
    duration_h: str = typer.Option(None, "--duration-h", metavar="FLOAT", help="duration (h)"),
    coupling: str = typer.Option(None, "--coupling", metavar="good|fair|poor"),
    v_dest: str = typer.Option(None, "--v-dest-cm", metavar="FLOAT",
                               help="destination hand height (cm): also scores the destination"),
    h_dest: str = typer.Option(None, "--h-dest-cm", metavar="FLOAT", help="default: --h-cm"),
    a_dest: str = typer.Option(None, "--a-dest-deg", metavar="FLOAT", help="default: --a-deg"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:  # fmt: skip
    """Revised NIOSH lifting equation: multipliers, RWL and LI at origin (and destination)."""
    p: list[str] = []
    vals = {o: _parse(o, r, p) for o, r in (("--load-kg", load_kg), ("--h-cm", h_cm),
            ("--v-cm", v_cm), ("--a-deg", a_deg), ("--freq-per-min", freq),
            ("--duration-h", duration_h))}  # fmt: skip
    vd = _parse("--v-dest-cm", v_dest, p, required=False)
    hd = _parse("--h-dest-cm", h_dest, p, required=False)
    ad = _parse("--a-dest-deg", a_dest, p, required=False)
    d = _parse("--d-cm", d_cm, p, required=False)
    if d_cm is None and v_dest is None:
        p.append("--d-cm: required unless --v-dest-cm is given; allowed range 0..300 cm")
    if coupling not in niosh.COUPLINGS:
        p.append(f"--coupling: got {coupling!r}; allowed: good, fair, poor")
    if p:
        _fail(p)
    v0 = vals["--v-cm"]
    if d is None:
        d = abs(vd - v0)
    origin = niosh.Location(vals["--h-cm"], v0, vals["--a-deg"])
    dest = None
    if vd is not None:
        dest = niosh.Location(hd if hd is not None else origin.h_cm, vd,
                              ad if ad is not None else origin.a_deg)  # fmt: skip
    task = niosh.evaluate_task(vals["--load-kg"], origin, dest, d, vals["--freq-per-min"],
                               vals["--duration-h"], coupling)  # fmt: skip
    if as_json:
        doc = {
            "li": task.li,
            "rwl_kg": task.governing.rwl_kg,
            "governing": task.governing.location,
            "risk": niosh.risk_band(task.li),
            "in_range": task.li is not None,
            "reasons": list(task.reasons),
            "origin": _end_json(task.origin),
            "destination": _end_json(task.destination),
        }
        typer.echo(json.dumps(doc, indent=2))
    else:
        typer.echo(_niosh_text(task))


def _read_json(opt: str, path: Path):
    try:
        return json.loads(path.read_text())
    except OSError as exc:
        _fail([f"{opt}: cannot read {path}: {exc.strerror}"])
    except json.JSONDecodeError as exc:
        _fail([f"{opt}: {path} is not valid JSON: {exc.msg} (line {exc.lineno})"])


def _problems(opt: str, err: ValidationError, models: tuple, where: str = "") -> list[str]:
    """One line per validation problem, naming the field and its allowed range."""
    out = []
    for e in err.errors(include_url=False):
        loc = ".".join(str(x) for x in e["loc"]) or "(input)"
        if e["type"] == "extra_forbidden":
            out.append(f"{opt} {where}{loc}: unknown field")
            continue
        rng = _field_range(models, str(e["loc"][-1])) if e["loc"] else ""
        msg = e["msg"].lower().removeprefix("value error, ")
        out.append(f"{opt} {where}{loc}: {msg}{rng}")
    return out


def _load_postures(path: Path) -> list[PostureInput]:
    raw = _read_json("--angles", path)
    items = raw if isinstance(raw, list) else [raw]
    out, problems = [], []
    for i, item in enumerate(items):
        try:
            out.append(PostureInput.model_validate(item))
        except ValidationError as err:
            where = f"[{i}]." if isinstance(raw, list) else ""
            problems += _problems("--angles", err, (PostureInput,), where)
    if problems:
        _fail(problems)
    if not out:
        _fail(["--angles: the file holds no posture"])
    return out


def _field_range(models: tuple, name: str) -> str:
    f = next((m.model_fields[name] for m in models if name in m.model_fields), None)
    if f is None:
        return ""
    ge = next((m.ge for m in f.metadata if getattr(m, "ge", None) is not None), None)
    gt = next((m.gt for m in f.metadata if getattr(m, "gt", None) is not None), None)
    le = next((m.le for m in f.metadata if getattr(m, "le", None) is not None), None)
    if le is None or (ge is None and gt is None):
        return ""
    return f"; allowed range {ge:g}..{le:g}" if ge is not None else f"; allowed > {gt:g}..{le:g}"


def _score_cmd(method: str, angles: Path, as_json: bool) -> None:
    items = _load_postures(angles)
    try:
        pa, ad = from_inputs(items)
    except ValueError as exc:
        _fail([f"--angles: {exc}"])
    mod = reba if method == "reba" else rula
    s = mod.score(pa, ad)
    frames = []
    for k in range(pa.n_frames):
        level, label = mod.action_level(int(s.final[k]))
        parts = {f: np.asarray(getattr(s, f))[k] for f in s.__dataclass_fields__}
        parts = {f: (int(v.max()) if v.ndim else int(v)) for f, v in parts.items()}
        frames.append({"score": int(s.final[k]), "action_level": level, "action": label,
                       "parts": parts})  # fmt: skip
    if as_json:
        typer.echo(json.dumps(frames[0] if len(frames) == 1 else frames, indent=2))
        return
    for k, f in enumerate(frames):
        parts = " ".join(f"{n}={v}" for n, v in f["parts"].items())
        typer.echo(f"[{k}] {method.upper()} {f['score']} ({f['action']}): {parts}")


@ergo_app.command("reba")
def reba_cmd(
    angles: Path = typer.Option(..., "--angles", help="JSON posture (or list of postures)"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """REBA score of postures given as angles in a JSON file."""
    _score_cmd("reba", angles, as_json)


@ergo_app.command("rula")
def rula_cmd(
    angles: Path = typer.Option(..., "--angles", help="JSON posture (or list of postures)"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """RULA score of postures given as angles in a JSON file."""
    _score_cmd("rula", angles, as_json)


@ergo_app.command("niosh-composite")
def niosh_composite_cmd(
    tasks: Path = typer.Option(..., "--tasks", help='JSON {"duration_h": h, "tasks": [...]}'),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """Composite lifting index (CLI) of a multi-task job."""
    raw = _read_json("--tasks", tasks)
    try:
        job = NioshJobInput.model_validate(raw)
    except ValidationError as err:
        _fail(_problems("--tasks", err, (NioshTaskInput, NioshJobInput)))
    results, comp = job.composite()
    if as_json:
        doc = {
            "cli": comp.cli,
            "risk": niosh.risk_band(comp.cli),
            "order": list(comp.order),
            "stli": list(comp.stli),
            "delta_li": list(comp.delta_li),
            "reasons": list(comp.reasons),
            "tasks": [{"origin": _end_json(r.origin), "destination": _end_json(r.destination)}
                      for r in results],
        }  # fmt: skip
        typer.echo(json.dumps(doc, indent=2))
        return
    for i, r in enumerate(results):
        typer.echo(f"task {i}:\n{_niosh_text(r)}")
    cli_s = f"{comp.cli:.2f}" if comp.cli is not None else "none"
    typer.echo(f"composite LI: {cli_s} ({niosh.risk_band(comp.cli)}); order {list(comp.order)}")
    for r in comp.reasons:
        typer.echo(f"  reason: {r}")


def register(app: typer.Typer) -> None:
    app.add_typer(ergo_app, name="ergo")
