"""Turn a core.runner Result into a stored Outcome; non-finite results become `diverged`."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path
from typing import Any

from service.models import JobStatus
from service.queue import ArtifactData, Outcome

MEDIA_TYPES = {
    ".json": "application/json",
    ".npz": "application/x-npz",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".html": "text/html",
    ".viser": "application/octet-stream",
}


def sanitize(obj: Any, path: str = "") -> tuple[Any, list[str]]:
    """JSON-safe copy (numpy scalars/arrays to Python, non-finite floats to None) and the
    paths of every non-finite value found."""
    if hasattr(obj, "tolist") and not isinstance(obj, str | bytes):
        obj = obj.tolist()  # numpy scalar or array
    if isinstance(obj, bool) or obj is None or isinstance(obj, str | int):
        return obj, []
    if isinstance(obj, float):
        return (obj, []) if math.isfinite(obj) else (None, [path or "(value)"])
    if isinstance(obj, dict):
        out, bad = {}, []
        for k, v in obj.items():
            out[str(k)], b = sanitize(v, f"{path}.{k}" if path else str(k))
            bad += b
        return out, bad
    if isinstance(obj, list | tuple):
        out_l, bad = [], []
        for i, v in enumerate(obj):
            val, b = sanitize(v, f"{path}[{i}]")
            out_l.append(val)
            bad += b
        return out_l, bad
    return str(obj), []


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite JSON constant {name}")


def result_document(result: Any) -> tuple[dict[str, Any], list[str]]:
    """Result.to_json() parsed strictly (str or dict accepted), sanitized, with bad paths."""
    doc = result.to_json()
    bad: list[str] = []
    if isinstance(doc, str | bytes):
        try:
            doc = json.loads(doc, parse_constant=_reject_constant)
        except ValueError as exc:
            bad.append(f"to_json: {exc}")
            doc = json.loads(doc)  # Python's json accepts NaN; sanitize below names the keys
    clean, more = sanitize(doc)
    return clean if isinstance(clean, dict) else {"value": clean}, bad + more


def artifacts_of(result: Any) -> tuple[ArtifactData, ...]:
    """Files written by Result.save(dir), read back as artifact blobs."""
    with tempfile.TemporaryDirectory(prefix="exechoi-result-") as d:
        result.save(Path(d))
        files = sorted(p for p in Path(d).rglob("*") if p.is_file())
        return tuple(
            ArtifactData(
                name=str(p.relative_to(d)),
                media_type=MEDIA_TYPES.get(p.suffix, "application/octet-stream"),
                data=p.read_bytes(),
            )
            for p in files
        )


def outcome_from_result(result: Any) -> Outcome:
    """The stored outcome of a finished run (succeeded, or failed as `diverged`)."""
    doc, bad = result_document(result)
    metrics, bad_m = sanitize(dict(getattr(result, "metrics", {}) or doc.get("metrics", {})))
    ergo, bad_e = sanitize(dict(getattr(result, "ergonomics", {}) or doc.get("ergonomics", {})))
    settings, _ = sanitize(dict(getattr(result, "settings", {}) or doc.get("settings", {})))
    bad += [f"metrics.{b}" for b in bad_m] + [f"ergonomics.{b}" for b in bad_e]
    envelope = doc.get("envelope") or getattr(result, "envelope", None)
    envelope, _ = sanitize(envelope) if envelope is not None else (None, [])
    diverged = bool(bad) or metrics.get("phys/failure_class") == "diverged"
    common = {"metrics": metrics, "ergonomics": ergo, "settings": settings, "summary": doc}
    if diverged:
        where = ", ".join(bad[:10]) if bad else "runner reported phys/failure_class = diverged"
        return Outcome(
            status=JobStatus.failed,
            error=f"the run diverged (non-finite values: {where})",
            failure_class="diverged",
            **common,
        )
    return Outcome(
        status=JobStatus.succeeded,
        artifacts=artifacts_of(result),
        envelope=envelope if isinstance(envelope, dict) else None,
        **common,
    )
