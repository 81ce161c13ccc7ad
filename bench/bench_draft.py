"""Benchmark: wall time of drafting the nominal example (Module A), compile included."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("spec", nargs="?", default=str(ROOT / "examples" / "lift_carry_place.yaml"))
    ap.add_argument("--repeat", type=int, default=2, help="drafts in this process (1st compiles)")
    ap.add_argument("--cold", action="store_true", help="disable the persistent XLA cache")
    args = ap.parse_args()
    if args.cold:
        os.environ["JAX_COMPILATION_CACHE_DIR"] = ""
    else:
        os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(ROOT / ".jax_cache"))
    t0 = time.perf_counter()
    from core.draft import make_draft
    from core.model import build
    from core.spec import load_spec

    sim = build(load_spec(args.spec))
    t_build = time.perf_counter() - t0
    rows = []
    for i in range(args.repeat):
        t = time.perf_counter()
        d = make_draft(sim)
        rows.append({"run": i, "draft_s": round(time.perf_counter() - t, 2),
                     "ik_s": round(d.diagnostics.get("ik_s", float("nan")), 2),
                     "feasible": d.feasible})  # fmt: skip
    out = {"spec": args.spec, "import_build_s": round(t_build, 2), "runs": rows,
           "cold_cache": args.cold, "load_avg_1min": os.getloadavg()[0]}  # fmt: skip
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
