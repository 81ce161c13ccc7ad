"""Revised NIOSH Lifting Equation (NIOSH Pub. 94-110): multipliers, RWL, LI and composite LI.

Metric form, RWL = LC · HM · VM · DM · AM · FM · CM with LC = 23 kg. Each function takes the
manual's measured quantity (cm, deg, lifts/min, h) and returns the multiplier.

Range rules (Applications Manual): H < 25 cm -> HM = 1, D < 25 cm -> DM = 1. H > 63 cm,
V > 175 cm, D > 175 cm, A > 135°, a zero FM (frequency above the table's limit) or a one-handed
lift put the task *outside the equation's range*: the multipliers are still reported, but RWL
and LI are None (never a number), with one reason per violated limit.

Frequency rule (ours, the manual only gives table rows): F ≤ 0.2 lifts/min uses the 0.2 row;
F on a row uses that row; F between two rows is linearly interpolated, except that an interval
whose upper row is 0.00 gives 0.00 (the zero marks a frequency the table already rejects, so
interpolating towards it would invent an acceptable value); F > 15 gives 0.00.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

LC_KG = 23.0
COUPLINGS = ("good", "fair", "poor")

# FM table rows (lifts/min) and values [row][duration column ≤1 h, 1–2 h, 2–8 h] for
# V < 75 cm and V ≥ 75 cm (Applications Manual Table 5).
FM_FREQ_PER_MIN = np.array([0.2, 0.5, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15], float)
_FM_COMMON = [
    (1.00, 0.95, 0.85),
    (0.97, 0.92, 0.81),
    (0.94, 0.88, 0.75),
    (0.91, 0.84, 0.65),
    (0.88, 0.79, 0.55),
    (0.84, 0.72, 0.45),
    (0.80, 0.60, 0.35),
    (0.75, 0.50, 0.27),
    (0.70, 0.42, 0.22),
    (0.60, 0.35, 0.18),
]
FM_V_LT75 = np.array(
    [
        *_FM_COMMON,
        (0.52, 0.30, 0.00),  # F = 9
        (0.45, 0.26, 0.00),  # 10
        (0.41, 0.00, 0.00),  # 11
        (0.37, 0.00, 0.00),  # 12
        (0.00, 0.00, 0.00),  # 13
        (0.00, 0.00, 0.00),  # 14
        (0.00, 0.00, 0.00),  # 15
    ]
)
FM_V_GE75 = np.array(
    [
        *_FM_COMMON,
        (0.52, 0.30, 0.15),  # F = 9
        (0.45, 0.26, 0.13),  # 10
        (0.41, 0.23, 0.00),  # 11
        (0.37, 0.21, 0.00),  # 12
        (0.34, 0.00, 0.00),  # 13
        (0.31, 0.00, 0.00),  # 14
        (0.28, 0.00, 0.00),  # 15
    ]
)
DURATION_LABELS = ("<=1 h", "1-2 h", "2-8 h")


def hm(h_cm: float) -> float:
    """Horizontal multiplier 25/H; H < 25 cm -> 1; H > 63 cm -> 0."""
    if h_cm < 0:
        raise ValueError(f"h_cm: must be >= 0 (got {h_cm})")
    if h_cm > 63.0:
        return 0.0
    return 1.0 if h_cm <= 25.0 else 25.0 / h_cm


def vm(v_cm: float) -> float:
    """Vertical multiplier 1 − 0.003·|V − 75|; V > 175 cm -> 0."""
    if v_cm < 0:
        raise ValueError(f"v_cm: must be >= 0 (got {v_cm})")
    return 0.0 if v_cm > 175.0 else 1.0 - 0.003 * abs(v_cm - 75.0)


def dm(d_cm: float) -> float:
    """Distance multiplier 0.82 + 4.5/D; D < 25 cm -> 1; D > 175 cm -> 0."""
    if d_cm < 0:
        raise ValueError(f"d_cm: must be >= 0 (got {d_cm})")
    if d_cm > 175.0:
        return 0.0
    return 1.0 if d_cm <= 25.0 else 0.82 + 4.5 / d_cm


def am(a_deg: float) -> float:
    """Asymmetric multiplier 1 − 0.0032·A; A > 135° -> 0."""
    if a_deg < 0:
        raise ValueError(f"a_deg: must be >= 0 (got {a_deg})")
    return 0.0 if a_deg > 135.0 else 1.0 - 0.0032 * a_deg


def duration_column(duration_h: float) -> int:
    """FM table column: 0 for ≤ 1 h, 1 for 1–2 h, 2 for 2–8 h."""
    if not 0.0 <= duration_h <= 8.0:
        raise ValueError(f"duration_h: must be in 0..8 h (got {duration_h})")
    return 0 if duration_h <= 1.0 else (1 if duration_h <= 2.0 else 2)


def fm(freq_per_min: float, duration_h: float, v_cm: float) -> float:
    """Frequency multiplier from the table, with the V < 75 / V ≥ 75 cm split (module doc)."""
    if freq_per_min < 0:
        raise ValueError(f"freq_per_min: must be >= 0 (got {freq_per_min})")
    col = FM_V_LT75 if v_cm < 75.0 else FM_V_GE75
    vals = col[:, duration_column(duration_h)]
    f = max(freq_per_min, 0.2)
    if f > FM_FREQ_PER_MIN[-1]:
        return 0.0
    hi = int(np.searchsorted(FM_FREQ_PER_MIN, f, side="left"))
    if FM_FREQ_PER_MIN[hi] == f:
        return float(vals[hi])
    lo = hi - 1
    if vals[hi] == 0.0:
        return 0.0
    w = (f - FM_FREQ_PER_MIN[lo]) / (FM_FREQ_PER_MIN[hi] - FM_FREQ_PER_MIN[lo])
    return float(vals[lo] + w * (vals[hi] - vals[lo]))


def cm(coupling: str, v_cm: float) -> float:
    """Coupling multiplier: good 1.00; fair 0.95 (V < 75 cm) / 1.00 (V ≥ 75 cm); poor 0.90."""
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling: must be one of {', '.join(COUPLINGS)} (got {coupling!r})")
    if coupling == "good":
        return 1.0
    if coupling == "poor":
        return 0.90
    return 0.95 if v_cm < 75.0 else 1.00


@dataclass(frozen=True)
class Location:
    """Hand position of one end of a lift: H, V (cm), asymmetry A (deg)."""

    h_cm: float
    v_cm: float
    a_deg: float


@dataclass(frozen=True)
class NioshResult:
    """The equation evaluated at one location (origin or destination) of one task."""

    location: str
    load_kg: float
    h_cm: float
    v_cm: float
    d_cm: float
    a_deg: float
    freq_per_min: float
    duration_h: float
    coupling: str
    hm: float
    vm: float
    dm: float
    am: float
    fm: float
    cm: float
    fi_rwl_kg: float | None  # frequency-independent RWL (FM = 1)
    rwl_kg: float | None  # None when outside the equation's range
    li: float | None
    reasons: tuple[str, ...] = field(default=())

    @property
    def in_range(self) -> bool:
        return not self.reasons

    @property
    def status(self) -> str:
        return "within the equation's range" if self.in_range else "outside the equation's range"


def _range_reasons(
    h: float, v: float, d: float, a: float, f_mult: float, f: float, dur: float, two_handed: bool
) -> list[str]:
    out = []
    if h > 63.0:
        out.append(f"H = {h:.1f} cm > 63 cm (HM = 0)")
    if v > 175.0:
        out.append(f"V = {v:.1f} cm > 175 cm (VM = 0)")
    if d > 175.0:
        out.append(f"D = {d:.1f} cm > 175 cm (DM = 0)")
    if a > 135.0:
        out.append(f"A = {a:.1f} deg > 135 deg (AM = 0)")
    if f_mult == 0.0:
        vside = "V < 75 cm" if v < 75.0 else "V >= 75 cm"
        col = DURATION_LABELS[duration_column(dur)]
        out.append(f"F = {f:g} lifts/min for {col} at {vside}: FM = 0 (beyond the table's limit)")
    if not two_handed:
        out.append("one-handed lift (the equation assumes two hands)")
    return out


def evaluate(
    load_kg: float,
    loc: Location,
    d_cm: float,
    freq_per_min: float,
    duration_h: float,
    coupling: str,
    location: str = "origin",
    two_handed: bool = True,
) -> NioshResult:
    """RWL and LI at one location. Raises ValueError naming the field for impossible input."""
    if not load_kg > 0:
        raise ValueError(f"load_kg: must be > 0 (got {load_kg})")
    mult = {
        "hm": hm(loc.h_cm),
        "vm": vm(loc.v_cm),
        "dm": dm(d_cm),
        "am": am(loc.a_deg),
        "fm": fm(freq_per_min, duration_h, loc.v_cm),
        "cm": cm(coupling, loc.v_cm),
    }
    reasons = _range_reasons(
        loc.h_cm, loc.v_cm, d_cm, loc.a_deg, mult["fm"], freq_per_min, duration_h, two_handed
    )
    fi = LC_KG * mult["hm"] * mult["vm"] * mult["dm"] * mult["am"] * mult["cm"]
    rwl = fi * mult["fm"]
    ok = not reasons
    return NioshResult(
        location=location,
        load_kg=load_kg,
        h_cm=loc.h_cm,
        v_cm=loc.v_cm,
        d_cm=d_cm,
        a_deg=loc.a_deg,
        freq_per_min=freq_per_min,
        duration_h=duration_h,
        coupling=coupling,
        fi_rwl_kg=fi if ok else None,
        rwl_kg=rwl if ok else None,
        li=load_kg / rwl if ok else None,
        reasons=tuple(reasons),
        **mult,
    )


@dataclass(frozen=True)
class TaskResult:
    """One lifting task: origin, optional destination, and the governing (larger-LI) end."""

    origin: NioshResult
    destination: NioshResult | None

    @property
    def governing(self) -> NioshResult:
        """The end with the larger LI; an out-of-range end governs (it cannot be scored)."""
        ends = [self.origin] + ([self.destination] if self.destination else [])
        bad = [e for e in ends if not e.in_range]
        if bad:
            return bad[0]
        return max(ends, key=lambda e: e.li or 0.0)

    @property
    def li(self) -> float | None:
        return self.governing.li

    @property
    def reasons(self) -> tuple[str, ...]:
        ends = [self.origin] + ([self.destination] if self.destination else [])
        return tuple(f"{e.location}: {r}" for e in ends for r in e.reasons)


def evaluate_task(
    load_kg: float,
    origin: Location,
    destination: Location | None,
    d_cm: float,
    freq_per_min: float,
    duration_h: float,
    coupling: str,
    two_handed: bool = True,
) -> TaskResult:
    """Evaluate a task at origin and (when given) destination; the task LI is the larger."""
    args = (d_cm, freq_per_min, duration_h, coupling)
    o = evaluate(load_kg, origin, *args, location="origin", two_handed=two_handed)
    d = None
    if destination is not None:
        d = evaluate(load_kg, destination, *args, location="destination", two_handed=two_handed)
    return TaskResult(o, d)


@dataclass(frozen=True)
class CompositeResult:
    """Composite lifting index of a multi-task job."""

    cli: float | None
    order: tuple[int, ...]  # task indices sorted by STLI, descending
    stli: tuple[float | None, ...]  # per task, input order
    delta_li: tuple[float, ...]  # incremental ΔLI per sorted position (first = STLI_1)
    reasons: tuple[str, ...]


def composite_li(tasks: Sequence[TaskResult]) -> CompositeResult:
    """CLI = STLI_1 + Σ_{k≥2} ΔLI_k (Applications Manual, composite lifting index).

    Tasks are renumbered by single-task LI (STLI) descending. With FILI_k = L_k / FIRWL_k and
    FM(ΣF) the FM looked up at the summed frequency of tasks 1..k (task k's V and the job's
    duration), ΔLI_k = FILI_k · (1/FM(F_1+..+F_k) − 1/FM(F_1+..+F_{k−1})). Each task is taken
    at its governing end. Any task outside the equation, or a zero FM at a summed frequency,
    makes the CLI None with the reason.
    """
    if not tasks:
        raise ValueError("tasks: need at least one task")
    gov = [t.governing for t in tasks]
    stli = tuple(g.li for g in gov)
    reasons = [f"task {i}: {r}" for i, t in enumerate(tasks) for r in t.reasons]
    if reasons:
        return CompositeResult(None, tuple(range(len(tasks))), stli, (), tuple(reasons))
    order = tuple(sorted(range(len(tasks)), key=lambda i: -(stli[i] or 0.0)))
    deltas = [float(stli[order[0]])]  # type: ignore[arg-type]
    f_sum = gov[order[0]].freq_per_min
    for i in order[1:]:
        g = gov[i]
        fm_prev = fm(f_sum, g.duration_h, g.v_cm)
        f_sum += g.freq_per_min
        fm_now = fm(f_sum, g.duration_h, g.v_cm)
        if fm_now == 0.0 or fm_prev == 0.0:
            why = f"task {i}: FM = 0 at the summed frequency {f_sum:g} lifts/min"
            return CompositeResult(None, order, stli, tuple(deltas), (why,))
        fili = g.load_kg / float(g.fi_rwl_kg)  # type: ignore[arg-type]
        deltas.append(fili * (1.0 / fm_now - 1.0 / fm_prev))
    return CompositeResult(float(sum(deltas)), order, stli, tuple(deltas), ())


def risk_band(li: float | None) -> str:
    """Interpretation of an LI: acceptable (≤ 1), increased (1–3), high (> 3)."""
    if li is None:
        return "outside the equation's range - redesign"
    return "acceptable" if li <= 1.0 else ("increased risk" if li <= 3.0 else "high risk")
