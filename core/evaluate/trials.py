"""Trial generator: N reproducible variants sampled from a spec's rigid-body trial family."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.spec import SpecError, VariantSpec, parse_spec

MAX_TRIES = 32  # resamples of one trial before giving up (e.g. jitter makes surfaces overlap)
SIZE_BOUNDS_M = (0.05, 1.2)  # ObjectSpec.size_m per-axis range
MASS_BOUNDS_KG = (0.5, 60.0)


@dataclass(frozen=True)
class Trial:
    """One sampled trial: a valid VariantSpec, its seed and the sampled family parameters."""

    index: int
    seed: int  # execution seed of this trial (also in spec.execution.seed)
    spec: VariantSpec
    params: dict[str, Any] = field(default_factory=dict)  # JSON-safe sampled values


def box_inertia_kgm2(mass_kg: float, size_m: tuple[float, float, float]) -> tuple[float, ...]:
    """Principal inertia of a solid uniform box about its centre: m (b² + c²) / 12, ..."""
    a, b, c = size_m
    return (
        mass_kg * (b * b + c * c) / 12,
        mass_kg * (a * a + c * c) / 12,
        mass_kg * (a * a + b * b) / 12,
    )


def trial_rng(seed: int, index: int, attempt: int = 0) -> np.random.Generator:
    """The explicit PRNG of trial `index` under `seed` (independent of N and of other trials)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index), int(attempt)]))


def _disc(rng: np.random.Generator, radius_m: float) -> np.ndarray:
    """A point uniform in the disc of `radius_m` (area-uniform: r = R √u)."""
    r = radius_m * math.sqrt(rng.uniform())
    a = rng.uniform(0.0, 2.0 * math.pi)
    return np.array([r * math.cos(a), r * math.sin(a)])


def sample_params(spec: VariantSpec, rng: np.random.Generator) -> dict[str, Any]:
    """Family parameters of one trial: size scale, mass (uniform in the family's range; density
    = mass / volume, inertia of the uniform box), start/goal offsets, transport speed."""
    fam = spec.trial_family
    scale = float(rng.uniform(*fam.size_scale))
    size = tuple(float(np.clip(s * scale, *SIZE_BOUNDS_M)) for s in spec.object.size_m)
    mass = float(np.clip(rng.uniform(*fam.mass_kg), *MASS_BOUNDS_KG))
    start = _disc(rng, fam.start_jitter_m)
    goal = _disc(rng, fam.goal_jitter_m)
    speed = float(rng.uniform(*fam.speed_m_s))
    volume = size[0] * size[1] * size[2]
    return {
        "size_scale": scale,
        "size_m": list(size),
        "mass_kg": mass,
        "density_kg_m3": mass / volume,
        "inertia_kgm2": list(box_inertia_kgm2(mass, size)),  # type: ignore[arg-type]
        "start_offset_m": start.tolist(),
        "goal_offset_m": goal.tolist(),
        "transport_speed_m_s": speed,
    }


def apply_params(spec: VariantSpec, p: dict[str, Any], seed: int) -> VariantSpec:
    """The spec of a trial: object size/mass, pick-up and platform moved, speed, seed."""
    data = spec.model_dump(mode="json")
    data["object"].update(size_m=list(p["size_m"]), mass_kg=p["mass_kg"], density_kg_m3=None)
    for surf, key in (("pickup", "start_offset_m"), ("platform", "goal_offset_m")):
        x, y = data["scene"][surf]["position_m"]
        data["scene"][surf]["position_m"] = [x + p[key][0], y + p[key][1]]
    data["task"]["transport_speed_m_s"] = p["transport_speed_m_s"]
    data["execution"]["seed"] = int(seed)
    data["name"] = f"{spec.name} / trial {p.get('index', 0)}"[:200]
    return parse_spec(json.loads(json.dumps(data)))


def trial_seed(seed: int, index: int) -> int:
    """A 31-bit execution seed derived from (seed, index)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0] >> 1)


def sample_trial(spec: VariantSpec, index: int, seed: int) -> Trial:
    """Trial `index` of `seed`: resampled (next attempt's PRNG) while the spec is invalid."""
    problems: list[str] = []
    for attempt in range(MAX_TRIES):
        p = {**sample_params(spec, trial_rng(seed, index, attempt)), "index": index}
        s = trial_seed(seed, index)
        try:
            return Trial(index=index, seed=s, spec=apply_params(spec, p, s), params=p)
        except SpecError as err:
            problems = err.problems
    raise SpecError(
        [f"trial_family: no valid trial {index} in {MAX_TRIES} samples; last: {problems[0]}"]
    )


def sample_trials(spec: VariantSpec, n: int, seed: int = 0) -> list[Trial]:
    """N trials of the spec's trial_family, reproducible by `seed` (trial i depends only on
    (seed, i), so the first n of a larger sample are the same trials)."""
    if not 1 <= n <= 100_000:
        raise SpecError([f"trials: must be 1..100000 (got {n})"])
    return [sample_trial(spec, i, seed) for i in range(n)]


def nominal_trial(spec: VariantSpec, seed: int | None = None) -> Trial:
    """The spec itself as trial 0 (no sampling), e.g. for a sweep around the nominal case."""
    s = spec.execution.seed if seed is None else int(seed)
    spec = spec.with_execution(seed=s)
    size = tuple(float(v) for v in spec.object.size_m)
    m = spec.object.resolved_mass_kg()
    params = {
        "size_scale": 1.0,
        "size_m": list(size),
        "mass_kg": m,
        "density_kg_m3": m / (size[0] * size[1] * size[2]),
        "inertia_kgm2": list(box_inertia_kgm2(m, size)),  # type: ignore[arg-type]
        "start_offset_m": [0.0, 0.0],
        "goal_offset_m": [0.0, 0.0],
        "transport_speed_m_s": spec.task.transport_speed_m_s,
        "index": 0,
    }
    return Trial(index=0, seed=s, spec=spec, params=params)
