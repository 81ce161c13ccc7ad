"""The variant spec: the one data type that flows from a planner's request to the simulator."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

SPEC_VERSION = 1

# 3DSSPP (2016) percentile stature (m) and body mass (kg), see shared/reference/ergonomics.md.
ANTHRO_TABLE: dict[str, dict[int, tuple[float, float]]] = {
    "male": {5: (1.6364, 62.32), 50: (1.7636, 86.36), 95: (1.8834, 125.02)},
    "female": {5: (1.5144, 50.84), 50: (1.6272, 72.08), 95: (1.7376, 115.08)},
}
_Z95 = 1.6448536269514722  # standard-normal z of the 95th percentile


class _Strict(BaseModel):
    model_config = ConfigDict(
        frozen=True, extra="forbid", strict=True, allow_inf_nan=False, validate_default=True
    )


def _f(lo: float, hi: float, unit: str, default: Any = ..., desc: str = "") -> Any:
    """A bounded float field whose description carries its unit (used in error messages)."""
    return Field(
        default,
        ge=lo,
        le=hi,
        description=f"{desc} [{unit}]".strip(),
        json_schema_extra={"unit": unit},
    )


Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


def _percentile_to_z(p: float) -> float:
    """Inverse standard-normal CDF by bisection (no scipy in the spec layer)."""
    lo, hi = -6.0, 6.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if 0.5 * (1.0 + math.erf(mid / math.sqrt(2.0))) < p / 100.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def anthropometry(sex: str, percentile: float) -> tuple[float, float]:
    """Stature (m) and body mass (kg) for a sex and percentile: piecewise-linear in z between
    the 3DSSPP 5th/50th/95th values (exact at those three)."""
    t = ANTHRO_TABLE[sex]
    z = _percentile_to_z(percentile)
    lo, hi = (t[5], t[50]) if z < 0 else (t[50], t[95])
    w = (z + _Z95) / _Z95 if z < 0 else z / _Z95
    return tuple(a + w * (b - a) for a, b in zip(lo, hi, strict=True))  # type: ignore[return-value]


class WorkerSpec(_Strict):
    """The worker: sex + percentile (5-95), or explicit stature and mass."""

    sex: Literal["male", "female"] = "male"
    percentile: float | None = Field(None, ge=5, le=95, description="population percentile [%]")
    stature_m: float | None = _f(1.40, 2.10, "m", None, "stature")
    mass_kg: float | None = _f(40.0, 160.0, "kg", None, "body mass")

    @model_validator(mode="after")
    def _one_way(self) -> WorkerSpec:
        explicit = (self.stature_m is not None, self.mass_kg is not None)
        if any(explicit) and not all(explicit):
            raise ValueError("give both stature_m and mass_kg, or a percentile")
        if all(explicit) and self.percentile is not None:
            raise ValueError("give either a percentile or explicit stature_m and mass_kg, not both")
        if not any(explicit) and self.percentile is None:
            raise ValueError("give a percentile (5-95) or explicit stature_m and mass_kg")
        return self

    def resolved(self) -> tuple[float, float]:
        """(stature_m, mass_kg) this worker stands for."""
        if self.stature_m is not None and self.mass_kg is not None:
            return self.stature_m, self.mass_kg
        assert self.percentile is not None
        return anthropometry(self.sex, self.percentile)


class ObjectSpec(_Strict):
    """The handled object: a rigid box."""

    size_m: tuple[
        Annotated[float, Field(ge=0.05, le=1.2)],
        Annotated[float, Field(ge=0.05, le=1.2)],
        Annotated[float, Field(ge=0.05, le=1.2)],
    ] = Field(description="box edge lengths x (depth), y (width between palms), z (height) [m]")
    mass_kg: float | None = _f(0.5, 60.0, "kg", None, "object mass")
    density_kg_m3: float | None = _f(10.0, 3000.0, "kg/m^3", None, "object density")
    friction: float = _f(0.05, 2.0, "-", 0.9, "Coulomb friction of the object surface")

    @model_validator(mode="after")
    def _mass_or_density(self) -> ObjectSpec:
        if (self.mass_kg is None) == (self.density_kg_m3 is None):
            raise ValueError("give exactly one of mass_kg or density_kg_m3")
        if self.resolved_mass_kg() > 60.0:
            raise ValueError(
                f"density_kg_m3 gives a {self.resolved_mass_kg():.1f} kg box; must be <= 60 kg"
            )
        return self

    def resolved_mass_kg(self) -> float:
        if self.mass_kg is not None:
            return self.mass_kg
        sx, sy, sz = self.size_m
        return float(self.density_kg_m3) * sx * sy * sz  # type: ignore[arg-type]


class SurfaceSpec(_Strict):
    """A horizontal support surface (a table-like box standing on the floor)."""

    height_m: float = _f(0.0, 2.5, "m", desc="top surface height")
    position_m: tuple[
        Annotated[float, Field(ge=-10, le=10)], Annotated[float, Field(ge=-10, le=10)]
    ] = Field(description="centre x, y [m]")
    size_m: tuple[
        Annotated[float, Field(ge=0.1, le=4.0)], Annotated[float, Field(ge=0.1, le=4.0)]
    ] = Field(description="footprint x, y [m]")

    def rect(self) -> tuple[float, float, float, float]:
        (x, y), (sx, sy) = self.position_m, self.size_m
        return x - sx / 2, x + sx / 2, y - sy / 2, y + sy / 2


class BoxObstacle(_Strict):
    kind: Literal["box"] = "box"
    size_m: tuple[
        Annotated[float, Field(ge=0.01, le=10)],
        Annotated[float, Field(ge=0.01, le=10)],
        Annotated[float, Field(ge=0.01, le=10)],
    ] = Field(description="box edge lengths [m]")
    position_m: tuple[
        Annotated[float, Field(ge=-10, le=10)],
        Annotated[float, Field(ge=-10, le=10)],
        Annotated[float, Field(ge=0, le=5)],
    ] = Field(description="box centre [m]")
    yaw_deg: float = _f(-180.0, 180.0, "deg", 0.0, "rotation about z")


class MeshObstacle(_Strict):
    kind: Literal["mesh"] = "mesh"
    mesh: str = Field(min_length=1, max_length=500, description="path to a mesh file (trimesh)")
    position_m: tuple[
        Annotated[float, Field(ge=-10, le=10)],
        Annotated[float, Field(ge=-10, le=10)],
        Annotated[float, Field(ge=0, le=5)],
    ] = Field(description="mesh origin [m]")
    scale: float = _f(0.001, 100.0, "-", 1.0, "uniform scale")

    @field_validator("mesh")
    @classmethod
    def _exists(cls, v: str, info: ValidationInfo) -> str:
        base = Path((info.context or {}).get("base_dir", "."))
        p = Path(v) if Path(v).is_absolute() else base / v
        if not p.is_file():
            raise ValueError(f"mesh file not found: {v}")
        return v


Obstacle = Annotated[BoxObstacle | MeshObstacle, Field(discriminator="kind")]


class SceneSpec(_Strict):
    floor_friction: float = _f(0.05, 2.0, "-", 0.9, "floor Coulomb friction")
    pickup: SurfaceSpec
    platform: SurfaceSpec
    obstacles: tuple[Obstacle, ...] = Field(default=(), max_length=32)
    clearance_offset_m: float = _f(-0.1, 0.1, "m", 0.0, "offset added to clearance margins")

    @model_validator(mode="after")
    def _no_overlap(self) -> SceneSpec:
        ax0, ax1, ay0, ay1 = self.pickup.rect()
        bx0, bx1, by0, by1 = self.platform.rect()
        if ax0 < bx1 and bx0 < ax1 and ay0 < by1 and by0 < ay1:
            raise ValueError("platform: goal platform footprint overlaps the pick-up surface")
        return self


Stage = Literal["lift", "carry", "place"]


class TaskSpec(_Strict):
    stages: tuple[Stage, ...] = Field(
        default=("lift", "carry", "place"), min_length=1, max_length=8
    )
    technique: Literal["squat", "stoop", "free"] = "squat"
    transport_speed_m_s: float = _f(0.2, 2.0, "m/s", 0.8, "walking speed while carrying")
    frequency_per_min: float = _f(0.0, 20.0, "1/min", 1.0, "lift frequency")
    duration_h: float = _f(0.0, 8.0, "h", 1.0, "work duration")
    coupling: Literal["good", "fair", "poor"] = Field(
        "fair",
        description="hand-object coupling (NIOSH): the lifting index's coupling multiplier; "
        "'good' (handles or hand-hold cut-outs) also gives the executed box a hand-hold over "
        "each palm, so it hangs on the hands instead of on the friction of their squeeze",
    )


class ModuleSwitches(_Strict):
    pcrnn: bool = True
    bsnn: bool = True
    lagbiopn: bool = True
    limn: bool = True


class ExecutionSpec(_Strict):
    dt_s: float = _f(1 / 240, 1 / 15, "s", 1 / 30, "control time step")
    # 8, not the paper's 2 (PhysX): at 30 Hz x 2 MuJoCo's step is 16.7 ms, its contact time
    # constant 33 ms, and the two-palm grip turns the box out of the hands (BENCHMARKS
    # "Execution physics (session 6)": box held to frame 187 at S = 8 vs 96 at S = 2).
    substeps: int = Field(8, ge=1, le=16, description="physics substeps per control step [-]")
    horizon: int = Field(300, ge=4, le=3000, description="control steps H [-]")
    iterations: int = Field(40, ge=0, le=500, description="gradient iterations R [-]")
    lr: float = _f(1e-6, 0.1, "-", 3e-4, "AdamW learning rate")
    grad_clip: float = _f(1e-3, 100.0, "-", 1.0, "global-norm gradient clip")
    # 0.08 since session 8: the firm-grip nominal succeeds from 0.07 up (0.05 fell or fell short)
    residual_bound_bw: float = _f(0.0, 1.0, "body weight", 0.08, "root residual bound")
    seed: int = Field(0, ge=0, le=2**31 - 1)
    precision: Literal["float32", "mixed", "float64"] = Field(
        "float32",
        description="float32; mixed = PCRNN's and BSNN's MLPs in bfloat16 (physics, parameters"
        " and optimiser float32); float64 = needs a worker started with JAX_ENABLE_X64=1",
    )
    # The contact physics defaults are those of the first nominal success (session 8, BENCHMARKS
    # "The first nominal success"): elliptic cone at impratio 2 with 8 Newton / 20 line-search
    # iterations (20 / 20 until session 18: the Newton solve converges within 8 on the family,
    # the line search does not within 12-15; BENCHMARKS "Solver iterations"),
    # palm torsion 0.08 m, the residual damped toward the draft's root velocity, an 8 % BW
    # bound. examples/lift_carry_place.yaml pins the earlier physics (pyramidal, 4 / 8, condim
    # 3, damping to rest, 5 % BW; it fails by object_drop at ~205), and so does every test shape.
    solver_iterations: int = Field(8, ge=1, le=50, description="Newton iterations [-]")
    ls_iterations: int = Field(20, ge=1, le=50, description="line-search iterations [-]")
    # The friction cone. Pyramidal lets a squeezed box creep down between the palms under
    # MuJoCo's soft friction: on the nominal draft (MuJoCo C, ID feed-forward + PD) it sank
    # 6-20 cm below the draft over the carry and left the hands at frame 187. Elliptic kept it
    # within ~5 cm and in hand (BENCHMARKS "Grip creep and the friction cone"), but needs ~20
    # line-search iterations at impratio 2 (session 7 cut Newton and line search together: at
    # 4-10 the solve diverged; session 18: the Newton count can be 8, the line search not 12-15);
    # impratio 1 ran at 10 but did not succeed. Its BPTT gradients need core.mjx_patches' third
    # patch (MJX 3.17's elliptic line search overflowed float32 in the backward pass: 0 %
    # finite). ~3x the cost per step.
    cone: Literal["pyramidal", "elliptic"] = Field(
        "elliptic",
        description="friction cone (elliptic needs ls_iterations ~20; pyramidal runs at 4 / 8)",
    )
    impratio: float = _f(1.0, 10.0, "-", 2.0, "frictional-to-normal impedance ratio")
    # Stance-leg balance (core.execute.balance): the feet in contact carry balance_gain × the
    # root PD beyond the residual bound. 0 = off (the paper's law).
    balance_gain: float = _f(0.0, 20.0, "-", 0.0, "stance-leg balance gain (0 = off)")
    # Torsional friction of the palm–object contacts (condim 4 when > 0): how hard a palm resists
    # the box turning about the palm's normal. A flat hand's pad spans ~17 x 8 cm, so mu x the
    # patch's mean lever is ~0.045 m; 0.08 stands in for fingers round the edges, which the
    # model lacks. With condim 3 (0) the two-palm grip is a pivot: on the nominal draft the box
    # turned 66 deg in the hands during the place and was set down on its side.
    grip_torsion_m: float = _f(0.0, 0.2, "m", 0.08, "palm-object torsional friction (0 = condim 3)")
    # The contacts' solref time constant (damping ratio 1), raised to 2 timesteps (MuJoCo's
    # stability floor). MuJoCo's default 0.02 s let the feet sink 0.5-1.1 cm into the floor
    # under the body's weight and at touchdown, the paper's Pen figure; at 0.01 s the eight eval
    # trials' deepest penetration fell to 0.22-0.54 cm and their slip peaks with it (BENCHMARKS
    # "Stiffer contacts (session 17)").
    contact_timeconst_s: float = _f(
        0.0, 0.1, "s", 0.01, "contact time constant (raised to 2 timesteps)"
    )
    # The root residual's PD damps toward the draft's root velocity (true) or toward rest
    # (false): damped toward rest it pulls a walking pelvis back by kd x speed (340 N at
    # 0.4 m/s, 8 x a 5 % BW bound), so the residual sits at its bound through the walk.
    root_velocity_target: bool = Field(
        True, description="root residual PD tracks the draft's root velocity (else damps to rest)"
    )
    modules: ModuleSwitches = Field(default_factory=ModuleSwitches)


class TrialFamily(_Strict):
    mass_kg: tuple[
        Annotated[float, Field(ge=0.5, le=60)], Annotated[float, Field(ge=0.5, le=60)]
    ] = (5.0, 25.0)
    size_scale: tuple[
        Annotated[float, Field(ge=0.5, le=2.0)], Annotated[float, Field(ge=0.5, le=2.0)]
    ] = (0.8, 1.2)
    start_jitter_m: float = _f(0.0, 0.5, "m", 0.1, "start-position jitter")
    goal_jitter_m: float = _f(0.0, 0.5, "m", 0.1, "goal-position jitter")
    speed_m_s: tuple[
        Annotated[float, Field(ge=0.2, le=2.0)], Annotated[float, Field(ge=0.2, le=2.0)]
    ] = (0.6, 1.0)

    @model_validator(mode="after")
    def _ordered(self) -> TrialFamily:
        for name in ("mass_kg", "size_scale", "speed_m_s"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: low bound {lo} is above high bound {hi}")
        return self


def _canonical(data: dict) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


# execution fields read only by Module B's optimiser (Alg. 2: R, the AdamW rate, the clip)
OPTIMISER_FIELDS = ("iterations", "lr", "grad_clip")


class VariantSpec(_Strict):
    """A manual-handling task variant, everything the simulator needs."""

    name: str = Field(min_length=1, max_length=200)
    worker: WorkerSpec
    object: ObjectSpec
    scene: SceneSpec
    task: TaskSpec = Field(default_factory=TaskSpec)
    execution: ExecutionSpec = Field(default_factory=ExecutionSpec)
    trial_family: TrialFamily = Field(default_factory=TrialFamily)

    @field_validator("name")
    @classmethod
    def _printable(cls, v: str) -> str:
        # PostgreSQL text cannot hold NUL, and no planner means a control character in a name
        bad = sorted({f"U+{ord(c):04X}" for c in v if ord(c) < 0x20 or ord(c) == 0x7F})
        if bad:
            forbidden = "U+0000..U+001F, U+007F"
            raise ValueError(
                f"must not contain control characters ({forbidden}; got {', '.join(bad)})"
            )
        return v

    def canonical_json(self) -> str:
        """Sorted, compact JSON of every field (defaults filled in)."""
        return _canonical(self.model_dump(mode="json"))

    def content_hash(self) -> str:
        """Stable SHA-256 of the canonical JSON (used for caching and idempotency)."""
        return hashlib.sha256(self.canonical_json().encode()).hexdigest()

    def prior_hash(self) -> str:
        """content_hash without the execution fields that steer only Module B's optimiser
        (OPTIMISER_FIELDS): what the distilled prior (Eq. 8, fitted before the first BPTT step)
        is versioned with, so an eval at another R or lr reuses it."""
        data = self.model_dump(mode="json")
        for name in OPTIMISER_FIELDS:
            data["execution"].pop(name)
        return hashlib.sha256(_canonical(data).encode()).hexdigest()

    def with_execution(self, **changes: Any) -> VariantSpec:
        """A copy with some execution settings replaced (validated)."""
        data = self.model_dump(mode="json")
        data["execution"].update(changes)
        return VariantSpec.model_validate_json(json.dumps(data))


class SpecError(ValueError):
    """A spec failed validation; `problems` holds one readable line per problem."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


def _bounds_for(loc: tuple[Any, ...]) -> tuple[Any, Any, str] | None:
    """(ge, le, unit) of the field at `loc` in VariantSpec, if it is bounded."""
    cls: Any = VariantSpec
    info = None
    for part in loc:
        if isinstance(part, int) or cls is None:
            continue
        fields = getattr(cls, "model_fields", None)
        if not fields or part not in fields:
            return None
        info = fields[part]
        ann = info.annotation
        cls = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    if info is None:
        return None
    ge = le = None
    for m in info.metadata:
        ge = getattr(m, "ge", ge)
        le = getattr(m, "le", le)
    extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
    return ge, le, str(extra.get("unit", ""))


def format_errors(err: ValidationError) -> list[str]:
    """One line per problem: `field.path: what is wrong (got X)`, with the allowed range."""
    lines = []
    for e in err.errors(include_url=False):
        raw = e["loc"]
        # drop the discriminator tag pydantic inserts after an obstacle's index
        loc = tuple(
            p
            for i, p in enumerate(raw)
            if not (p in ("box", "mesh") and i > 0 and isinstance(raw[i - 1], int))
        )
        path = ".".join(str(p) for p in loc) or "(spec)"
        ctx, got, kind = e.get("ctx") or {}, e.get("input"), e["type"]
        got_s = repr(got) if isinstance(got, str) else json.dumps(got, default=str)[:60]
        if kind in ("less_than_equal", "greater_than_equal", "less_than", "greater_than"):
            op = {
                "less_than_equal": "<=",
                "greater_than_equal": ">=",
                "less_than": "<",
                "greater_than": ">",
            }[kind]
            bound = next(iter(ctx.values()))
            msg = f"must be {op} {bound} (got {got_s})"
            b = _bounds_for(loc)
            if b and b[0] is not None and b[1] is not None:
                msg += f"; allowed range {b[0]}..{b[1]}" + (
                    f" {b[2]}" if b[2] not in ("", "-") else ""
                )
        elif kind == "finite_number":
            msg = f"must be a finite number (got {got_s})"
        elif kind == "extra_forbidden":
            msg = "unknown field"
        elif kind == "missing":
            msg = "required field is missing"
        elif kind == "value_error":
            msg = str(ctx.get("error", e["msg"]))
            if ":" in msg.split(" ")[0]:
                sub, msg = msg.split(":", 1)
                path = f"{path}.{sub}" if path != "(spec)" else sub
                msg = msg.strip()
        elif kind in ("literal_error", "union_tag_invalid"):
            msg = f"{e['msg'].lower()} (got {got_s})"
        else:
            msg = f"{e['msg'].lower()} (got {got_s})"
        lines.append(f"{path}: {msg}")
    return lines


def parse_spec(data: Any, base_dir: str | Path = ".") -> VariantSpec:
    """Validate a spec from a mapping (as loaded from YAML/JSON). Raises SpecError."""
    try:
        text = json.dumps(data, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise SpecError([f"(spec): not JSON-serialisable: {exc}"]) from exc
    return parse_spec_json(text, base_dir)


def parse_spec_json(text: str | bytes, base_dir: str | Path = ".") -> VariantSpec:
    """Validate a spec from JSON text (NaN/Infinity literals are rejected per field)."""
    try:
        return VariantSpec.model_validate_json(text, context={"base_dir": str(base_dir)})
    except ValidationError as err:
        raise SpecError(format_errors(err)) from err


def load_spec(path: str | Path) -> VariantSpec:
    """Load a spec from a .yaml/.yml/.json file. Raises SpecError (also for unreadable files)."""
    p = Path(path)
    try:
        raw = p.read_text()
    except OSError as exc:
        raise SpecError([f"(file) {p}: cannot read: {exc.strerror}"]) from exc
    try:
        data = json.loads(raw) if p.suffix == ".json" else yaml.safe_load(raw)
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        raise SpecError([f"(file) {p}: not valid YAML/JSON: {str(exc).splitlines()[0]}"]) from exc
    if not isinstance(data, dict):
        raise SpecError([f"(file) {p}: top level must be a mapping"])
    return parse_spec(data, base_dir=p.parent)
