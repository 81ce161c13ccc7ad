"""The ONE entry point the service calls: run(spec, method) -> Result. The impure shell.

Timing, IO, package versions and the in-process cache of compiled functions live here; the
engine below (core.execute, core.metrics) is pure. Module-level imports stay light: the service
imports this module in its worker before JAX is configured, so jax/mujoco load inside run().
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from core.methods import METHODS
from core.spec import VariantSpec

_COMPILED: dict[tuple, Any] = {}  # (model shape, H, S, dt, method kind) -> Compiled


class Cancelled(RuntimeError):
    """should_stop() asked the run to stop."""


class Infeasible(ValueError):
    """The drafter rejected the variant (e.g. platform above reach); `reason` says why."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def _json_safe(x: Any) -> Any:
    """Plain JSON values; non-finite floats become None (callers mark the run diverged)."""
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if hasattr(x, "tolist"):
        return _json_safe(x.tolist())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


@dataclass
class Result:
    """metrics (phys/...), ergonomics (ergo/...), arrays, settings, draft_report, history."""

    metrics: dict[str, Any]
    ergonomics: dict[str, Any]
    arrays: dict[str, Any]
    settings: dict[str, Any]
    draft_report: dict[str, Any]
    history: list[dict[str, Any]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """JSON-safe summary (no arrays, no NaN: a non-finite metric marks the run diverged)."""
        metrics = dict(self.metrics)
        if any(isinstance(v, float) and not math.isfinite(v) for v in metrics.values()):
            metrics["phys/failure_class"] = "diverged"
            metrics["phys/success"] = False
        doc = {
            "metrics": metrics,
            "ergonomics": self.ergonomics,
            "settings": self.settings,
            "draft_report": self.draft_report,
            "history": self.history,
        }
        return _json_safe(doc)

    def save(self, out_dir: str | Path) -> tuple[Path, Path]:
        """Write result.json and rollout.npz into out_dir (created)."""
        import numpy as np

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        js = out / "result.json"
        js.write_text(json.dumps(self.to_json(), indent=2, allow_nan=False))
        npz = out / "rollout.npz"
        np.savez_compressed(npz, **{k: np.asarray(v) for k, v in self.arrays.items()})
        return js, npz


# Physics needs full float32 matmuls. On recent NVIDIA GPUs JAX computes float32 dots in TF32
# by default (10-bit mantissa), and MJX's mass matrix, Jacobians and constraint solver are dots.
# A CPU computes float32 fully either way, so CPU graphs (and their compile caches) stay as they
# are. EXECHOI_MATMUL_PRECISION overrides it ("default" keeps JAX's own choice).
MATMUL_PRECISION = "highest"


def matmul_precision_for(backend: str, override: str | None = None) -> str | None:
    """The jax_default_matmul_precision to set for `backend` (None: leave JAX's default)."""
    if override:
        return None if override == "default" else override
    return None if backend == "cpu" else MATMUL_PRECISION


def configure_jax() -> None:
    import jax

    cache = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if cache:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    want = matmul_precision_for(
        jax.default_backend(), os.environ.get("EXECHOI_MATMUL_PRECISION") or None
    )
    if want is not None and jax.config.jax_default_matmul_precision != want:
        jax.config.update("jax_default_matmul_precision", want)


def runtime_settings() -> dict[str, Any]:
    """The JAX backend, device kind and matmul precision the physics ran with."""
    import jax

    return {
        "backend": jax.default_backend(),
        "device": str(jax.devices()[0].device_kind),
        "device_count": jax.device_count(),
        "matmul_precision": jax.config.jax_default_matmul_precision or "default",
    }


def package_versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "optax", "equinox", "numpy", "exechoi"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "absent"
    return out


def compiled_for(lay: Any, horizon: int, substeps: int, dt_s: float, method: str) -> Any:
    """In-process cache: a worker reuses compiled functions across jobs of one shape."""
    from core.execute.engine import compile_fns

    kind = {"draft-only": "replay", "pd-only": "forward"}.get(method, "bptt")
    key = (lay.key(), horizon, substeps, round(dt_s, 9), kind)
    if key not in _COMPILED:
        _COMPILED[key] = compile_fns(lay, horizon, substeps, dt_s)
    return _COMPILED[key]


def _notify(progress: Callable[[dict], None] | None, msg: dict) -> None:
    if progress is not None:
        progress(msg)


def run(
    spec: VariantSpec,
    method: str = "exechoi",
    *,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> Result:
    """Draft, execute and score one variant (see docs/INTERFACES.md for the contract).

    Raises ValueError for an unknown method, Infeasible when the drafter rejects the variant,
    Cancelled when should_stop() returns True.
    """
    if method not in METHODS:
        raise ValueError(f"method: must be one of {', '.join(METHODS)} (got {method!r})")
    configure_jax()
    from core.execute.pipeline import execute

    t0 = time.perf_counter()
    out = execute(spec, method, compiled_for, progress=progress, should_stop=should_stop)
    out.settings["wall_s"] = round(time.perf_counter() - t0, 3)
    out.settings["packages"] = package_versions()
    out.settings["runtime"] = runtime_settings()
    return out


def evaluate(
    spec: VariantSpec,
    method: str | list[str] = "exechoi",
    *,
    trials: int = 1,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    **kw: Any,
) -> Result:
    """Service kind `eval`: every method (a comma list allowed) on `trials` sampled trials;
    forwards to core.evaluate.runner_api.evaluate (to_json() has "table")."""
    configure_jax()
    from core.evaluate.runner_api import evaluate as _evaluate

    methods = method.split(",") if isinstance(method, str) else list(method)
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ValueError(f"method: must be one of {', '.join(METHODS)} (got {bad[0]!r})")
    return _evaluate(spec, methods, trials=trials, progress=progress, should_stop=should_stop, **kw)


def sweep(
    spec: VariantSpec,
    method: str = "exechoi",
    *,
    grid: dict[str, list[float]],
    trials: int = 1,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    **kw: Any,
) -> Result:
    """Service kind `sweep`: re-execute the fixed draft over the grid, `trials` replays per
    cell; forwards to core.evaluate.runner_api.sweep (to_json() has "envelope")."""
    if method not in METHODS:
        raise ValueError(f"method: must be one of {', '.join(METHODS)} (got {method!r})")
    configure_jax()
    from core.evaluate.runner_api import sweep as _sweep

    return _sweep(
        spec, method, grid=grid, trials=trials, progress=progress, should_stop=should_stop, **kw
    )
