"""Write the eval family's sampled trials as spec files, to run one of them on its own.

    .venv/bin/python bench/export_trials.py [--spec examples/lift_carry_place_firm_grip.yaml]
        [--trials 4] [--seeds 2] --out DIR

The trials are those `exechoi eval SPEC --trials N --seeds K` executes (seeds spec seed + 0..K-1,
core.evaluate.trials.sample_trials), as DIR/s{seed}_i{index}.yaml; prints each with its mass.
Then e.g. `bench/diag_execution.py --spec DIR/s1_i2.yaml` (C) or `exechoi execute DIR/s1_i2.yaml`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "examples" / "lift_carry_place_firm_grip.yaml"))
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    from core.evaluate.trials import sample_trials
    from core.spec import load_spec

    spec = load_spec(args.spec)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for k in range(args.seeds):
        seed = spec.execution.seed + k
        for t in sample_trials(spec, args.trials, seed):
            path = out / f"s{seed}_i{t.index}.yaml"
            path.write_text(yaml.safe_dump(t.spec.model_dump(mode="json")))
            print(f"{path}  mass {t.spec.object.resolved_mass_kg():.1f} kg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
