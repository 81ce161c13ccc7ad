"""Live comparisons: one loopback viser server per open comparison, built once, closed when idle."""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

from planner_ui.data import VariantData
from planner_ui.variant import VariantScene, build_scene

log = logging.getLogger("exechoi.planner_ui")


@dataclass
class LiveComparison:
    """A running comparison: its viser server (127.0.0.1, ephemeral port) and GUI."""

    comparison_id: str
    owner: str
    server: Any
    gui: Any
    scenes: list[VariantScene]
    connections: int = 0
    last_used: float = field(default_factory=time.monotonic)

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def close(self) -> None:
        self.gui.stop()
        self.server.stop()


class SceneCache:
    """Derived scenes by (job id, result sha) so reopening or exporting skips the host pass."""

    def __init__(self, max_items: int = 24):
        self._items: OrderedDict[tuple[str, str], VariantScene] = OrderedDict()
        self._lock = threading.Lock()
        self.max_items = max_items

    def get(self, data: VariantData, version: str) -> VariantScene:
        key = (data.job_id, version)
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        scene = build_scene(data)
        with self._lock:
            self._items[key] = scene
            while len(self._items) > self.max_items:
                self._items.popitem(last=False)
        return scene


class LiveRegistry:
    """At most `max_live` comparisons run at once; the least recently used idle one goes first,
    and any without connections for `idle_s` is closed by `sweep()`."""

    def __init__(self, max_live: int = 4, idle_s: float = 600.0):
        self.max_live, self.idle_s = max_live, idle_s
        self.scenes = SceneCache()
        self._live: dict[str, LiveComparison] = {}
        self._lock = threading.Lock()
        self._building: dict[str, threading.Lock] = {}

    def get(self, comparison_id: str) -> LiveComparison | None:
        with self._lock:
            return self._live.get(comparison_id)

    def open(
        self,
        comparison_id: str,
        owner: str,
        variants: list[tuple[VariantData, str]],
        *,
        picker_jobs: list[dict[str, Any]] | None = None,
        recording_url: str | None = None,
    ) -> LiveComparison:
        """The running comparison, started if needed (blocking: builds models; call in a thread)."""
        from planner_ui.gui import open_live

        with self._lock:
            build_lock = self._building.setdefault(comparison_id, threading.Lock())
        with build_lock:  # concurrent first connections build it once
            live = self.get(comparison_id)
            if live is not None:
                live.last_used = time.monotonic()
                return live
            scenes = [self.scenes.get(v, ver) for v, ver in variants]
            server, gui = open_live(scenes, picker_jobs=picker_jobs, recording_url=recording_url)
            live = LiveComparison(comparison_id, owner, server, gui, scenes)
            with self._lock:
                self._live[comparison_id] = live
            self._evict()
            return live

    def _evict(self) -> None:
        with self._lock:
            extra = len(self._live) - self.max_live
            idle = sorted(
                (c for c in self._live.values() if c.connections == 0), key=lambda c: c.last_used
            )
            gone = idle[: max(extra, 0)]
            for c in gone:
                self._live.pop(c.comparison_id, None)
        for c in gone:
            c.close()

    def sweep(self, now: float | None = None) -> list[str]:
        """Close comparisons idle (no connection) for longer than idle_s; their ids."""
        now = time.monotonic() if now is None else now
        with self._lock:
            gone = [
                c
                for c in self._live.values()
                if c.connections == 0 and now - c.last_used > self.idle_s
            ]
            for c in gone:
                self._live.pop(c.comparison_id, None)
        for c in gone:
            c.close()
        return [c.comparison_id for c in gone]

    def close_all(self) -> None:
        with self._lock:
            items = list(self._live.values())
            self._live.clear()
        for c in items:
            try:
                c.close()
            except Exception:
                log.exception("closing comparison %s", c.comparison_id)
