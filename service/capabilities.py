"""Which job kinds core.runner offers, read from its source so HTTP handlers never import jax."""

from __future__ import annotations

import ast
import importlib.util
from functools import lru_cache
from pathlib import Path

# kind -> the core.runner function a worker calls for it
KIND_FUNCTIONS = {"execute": "run", "draft": "run", "eval": "evaluate", "sweep": "sweep"}


def _runner_path() -> Path | None:
    try:
        found = importlib.util.find_spec("core.runner")
    except (ImportError, ValueError):
        return None
    return Path(found.origin) if found and found.origin else None


@lru_cache(maxsize=8)
def _top_level_names(path: str, mtime_ns: int) -> frozenset[str]:
    tree = ast.parse(Path(path).read_text())
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.ImportFrom | ast.Import):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return frozenset(names)


def runner_names() -> frozenset[str] | None:
    """Top-level names defined in core/runner.py, or None when it does not exist yet."""
    path = _runner_path()
    if path is None or not path.is_file():
        return None
    return _top_level_names(str(path), path.stat().st_mtime_ns)


def kind_available(kind: str) -> bool:
    """execute/draft are the runner's contract (`run`) and always accepted; eval and sweep
    only once core.runner defines `evaluate` / `sweep`."""
    if kind in ("execute", "draft"):
        return True
    names = runner_names()
    return names is not None and KIND_FUNCTIONS[kind] in names
