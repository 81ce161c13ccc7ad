"""Parsing of eval/sweep command-line values (one readable problem line each)."""

from __future__ import annotations

import numpy as np

from core.spec import SpecError


def parse_window(text: str | None) -> tuple[int | str, int] | None:
    """ "START:FRAMES" (START = frame index, draft event name or "grasp") or None."""
    if not text:
        return None
    start, sep, frames = text.partition(":")
    if not sep or not frames.strip().isdigit():
        raise SpecError([f"--window: expected START:FRAMES, e.g. grasp:24 (got {text!r})"])
    s: int | str = int(start) if start.strip().lstrip("-").isdigit() else start.strip()
    n = int(frames)
    if not 4 <= n <= 3000:
        raise SpecError([f"--window: FRAMES must be 4..3000 (got {n})"])
    return s, n


def parse_axis(
    name: str, text: str, default_range: tuple[float, float], allow_count: bool = True
) -> list[float]:
    """Grid values: a count N (N points evenly over default_range; only where allow_count),
    "LO:HI:N", or "a,b,c"."""
    t = text.strip()
    try:
        if allow_count and t.isdigit():
            n = int(t)
            if not 1 <= n <= 64:
                raise SpecError([f"--{name}: a count must be 1..64 (got {n})"])
            lo, hi = default_range
            return np.linspace(lo, hi, n).round(6).tolist() if n > 1 else [(lo + hi) / 2]
        if t.count(":") == 2:
            lo, hi, n = t.split(":")
            if not n.isdigit() or not 1 <= int(n) <= 64:
                raise SpecError([f"--{name}: LO:HI:N needs N in 1..64 (got {n!r})"])
            return np.linspace(float(lo), float(hi), int(n)).round(6).tolist()
        return [float(v) for v in t.split(",") if v.strip()]
    except ValueError:
        raise SpecError([f"--{name}: expected N, LO:HI:N or a,b,c (got {text!r})"]) from None


def parse_methods(text: str) -> list[str]:
    from core.evaluate.eval import check_methods

    return check_methods([m.strip() for m in text.split(",") if m.strip()])
