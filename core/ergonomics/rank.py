"""Variant ranking with the executability gate.

Order (documented rule): executable variants first, then lexicographically by
  1. NIOSH LI ascending, rounded to 0.01 (an LI outside the equation's range ranks after every
     numeric LI: it means "redesign"; a variant with no lift (LI not applicable) ranks after
     those in range and before out-of-range ones — it cannot be compared on LI);
  2. REBA peak ascending;
  3. L4/L5 compression peak ascending, rounded to 1 N;
  4. job_id, so the order is deterministic.
Variants that failed execution come last, in job_id order, labelled "not executable" — their
ergonomic numbers (if any) describe a motion that did not happen and never make them "safe".
Where the draft's required torques, held for `ergo/required_strength_sustained_s`, exceed a
joint's 50th-percentile strength (`ergo/required_strength_sustained_peak` >= 1), the reason
says which joint and by how much.
"""

from __future__ import annotations

import math
from typing import Any

from core.ergonomics.niosh import risk_band


def _li_key(ergo: dict) -> tuple[int, float]:
    li = ergo.get("ergo/niosh_li")
    if isinstance(li, (int, float)) and math.isfinite(li):
        return 0, round(float(li), 2)
    status = str(ergo.get("ergo/niosh_status", ""))
    return (1, 0.0) if status.startswith("not applicable") else (2, 0.0)


def _num(ergo: dict, key: str) -> float:
    v = ergo.get(key)
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else math.inf


def _reason(v: dict) -> str:
    e = v.get("ergo") or {}
    li = e.get("ergo/niosh_li")
    li_s = f"LI {li:.2f} ({risk_band(li)})" if isinstance(li, (int, float)) else (
        f"LI {e.get('ergo/niosh_status', 'missing')}")  # fmt: skip
    if e.get("ergo/niosh_reason"):
        li_s += f" [{e['ergo/niosh_reason']}]"
    reba = e.get("ergo/reba_peak")
    comp = e.get("ergo/l4l5_compression_peak_n")
    parts = [li_s]
    parts.append(f"REBA peak {reba} ({e.get('ergo/reba_action', '?')})" if reba is not None
                 else "REBA missing")  # fmt: skip
    parts.append(f"L4/L5 {comp:.0f} N ({e.get('ergo/l4l5_band', '?')})" if comp is not None
                 else "L4/L5 missing")  # fmt: skip
    if beyond := _beyond_strength(e):
        parts.append(beyond)
    return "executable; " + "; ".join(parts)


def _beyond_strength(ergo: dict) -> str:
    """'the drafted motion needs 1.41 x the l_shoulder_abd's strength for 0.5 s (8 % of
    workers capable)' when the draft's demand held for ergo/required_strength_sustained_s
    exceeds the 50th-percentile strength (brief peaks of the draft's accelerations do not)."""
    peak = ergo.get("ergo/required_strength_sustained_peak")
    if not isinstance(peak, (int, float)) or not math.isfinite(peak) or peak < 1.0:
        return ""
    pct = ergo.get("ergo/required_strength_sustained_pct_capable")
    pct_s = f" ({pct:.0f} % of workers capable)" if isinstance(pct, (int, float)) else ""
    joint = ergo.get("ergo/required_strength_sustained_joint", "?")
    held = ergo.get("ergo/required_strength_sustained_s", "?")
    return f"the drafted motion needs {peak:.2f} x the {joint}'s strength for {held} s{pct_s}"


def _fail_reason(v: dict) -> str:
    phys = v.get("phys") or {}
    why = phys.get("phys/failure_class") or phys.get("phys/failure") or "execution failed"
    out = f"not executable ({why}): not ranked on ergonomics"
    beyond = _beyond_strength(v.get("ergo") or {})
    return f"{out}; {beyond}" if beyond else out


def rank_variants(variants: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Order variants best first.

    Args:
      variants: each {job_id, executable: bool, ergo: dict, phys: dict}.
    Returns: a list of {rank, job_id, executable, status, reason, niosh_li, reba_peak,
      l4l5_compression_peak_n}; rank 1 is best; non-executable variants are last.
    """
    for i, v in enumerate(variants):
        if "job_id" not in v or not isinstance(v.get("executable"), bool):
            raise ValueError(f"variants[{i}]: needs job_id and executable (bool)")
    ok = [v for v in variants if v["executable"]]
    bad = sorted((v for v in variants if not v["executable"]), key=lambda v: str(v["job_id"]))

    def key(v: dict) -> tuple:
        e = v.get("ergo") or {}
        comp = _num(e, "ergo/l4l5_compression_peak_n")
        return (*_li_key(e), _num(e, "ergo/reba_peak"),
                round(comp) if math.isfinite(comp) else comp, str(v["job_id"]))  # fmt: skip

    out = []
    for rank, v in enumerate([*sorted(ok, key=key), *bad], start=1):
        e = v.get("ergo") or {}
        out.append(
            {
                "rank": rank,
                "job_id": v["job_id"],
                "executable": v["executable"],
                "status": "executable" if v["executable"] else "not executable",
                "reason": _reason(v) if v["executable"] else _fail_reason(v),
                "niosh_li": e.get("ergo/niosh_li"),
                "reba_peak": e.get("ergo/reba_peak"),
                "l4l5_compression_peak_n": e.get("ergo/l4l5_compression_peak_n"),
            }
        )
    return out
