"""The comparison's control panel: timeline, colouring, metric table, plots, heatmap, job picker."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import viser

from planner_ui.comparison import ComparisonView, variant_label
from planner_ui.panels import heatmap_html, job_picker_markdown, legend_html, metric_table_html
from planner_ui.variant import SIGNALS, VariantScene

EVENT_HALF_WINDOW_S = 1.0
NO_SIGNAL = "none"


def _signal_trace(sc: VariantScene, signal: str) -> np.ndarray:
    """(T+1,) the signal's worst body per frame."""
    return np.max(sc.body_signal[signal], axis=1)


def event_plot_data(sc: VariantScene, signal: str) -> tuple[tuple[np.ndarray, ...], list[str]]:
    """x = time relative to each event [s]; one series per event (lift onset, placement, …).

    Without reported events the whole run is plotted against time."""
    y = _signal_trace(sc, signal)
    events = {}
    rep = sc.data.summary.get("draft_report") or {}
    if isinstance(rep, dict) and isinstance(rep.get("events"), dict):
        events = {k: int(v) for k, v in rep["events"].items() if isinstance(v, int | float)}
    if not events:
        t = np.arange(len(y)) * sc.dt_s
        return (t, y), ["whole run"]
    w = round(EVENT_HALF_WINDOW_S / sc.dt_s)
    offs = np.arange(-w, w + 1)
    cols, names = [offs * sc.dt_s], []
    for name, k in sorted(events.items(), key=lambda kv: kv[1])[:4]:
        idx = np.clip(k + offs, 0, len(y) - 1)
        cols.append(y[idx])
        names.append(name)
    return tuple(cols), names


STROKES = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e")


class ComparisonGui:
    """GUI for one ComparisonView on its own server; a thread advances time while playing."""

    def __init__(
        self,
        view: ComparisonView,
        *,
        picker_jobs: list[dict[str, Any]] | None = None,
        recording_url: str | None = None,
    ):
        self.view, self.server = view, view.server
        gui = self.server.gui
        gui.configure_theme(control_width="large", dark_mode=False)
        labels = [variant_label(sc) for sc in view.scenes]
        with gui.add_folder("Timeline"):
            self.playing = gui.add_checkbox("Playing", initial_value=False)
            self.frame_slider = gui.add_slider(
                "Frame", min=0, max=max(view.n_frames - 1, 1), step=1, initial_value=0
            )
            self.speed = gui.add_slider("Speed ×", min=0.1, max=4.0, step=0.1, initial_value=1.0)
            self.time_text = gui.add_markdown(self._time_md())
        with gui.add_folder("View"):
            self.layout = gui.add_dropdown("Layout", ("lanes", "ghost"), initial_value=view.layout)
            self.selected = gui.add_dropdown("Selected", tuple(labels), initial_value=labels[0])
            self.signal = gui.add_dropdown(
                "Colour by", (NO_SIGNAL, *SIGNALS), initial_value=view.signal or NO_SIGNAL
            )
            self.legend = gui.add_html(self._legend())
        with gui.add_folder("Metrics"):
            self.table = gui.add_html(
                metric_table_html(
                    [(lbl, sc.data.metrics) for lbl, sc in zip(labels, view.scenes, strict=False)]
                )
            )
        with gui.add_folder("Event-aligned"):
            self.plot = self._add_plot()
        with gui.add_folder("Sweep feasibility", expand_by_default=False):
            env = next((sc.data.envelope for sc in view.scenes if sc.data.envelope), None)
            self.heatmap = gui.add_html(heatmap_html(env))
        with gui.add_folder("Jobs", expand_by_default=False):
            ids = [sc.data.job_id for sc in view.scenes]
            self.picker = gui.add_markdown(job_picker_markdown(picker_jobs or [], ids))
            if recording_url:
                gui.add_markdown(
                    f"[Download .viser recording]({recording_url}?format=viser) · "
                    f"[self-contained HTML]({recording_url}?format=html)"
                )
        self._wire(labels)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play_loop, daemon=True, name="ui-playback")
        self._thread.start()

    def _time_md(self) -> str:
        v = self.view
        return f"t = {v.time_s():.2f} s of {(v.n_frames - 1) * v.dt_s:.2f} s"

    def _legend(self) -> str:
        s = self.view.signal
        if s is None:
            return "<div style='font-size:12px'>Bodies in their own colours.</div>"
        label, unit, lo, hi = SIGNALS[s]
        notes = sorted({n for sc in self.view.scenes for n in sc.notes})
        src = sorted({sc.force_source for sc in self.view.scenes})
        extra = "".join(f"<div style='font-size:11px'>{n}</div>" for n in notes)
        extra += f"<div style='font-size:11px'>contact arrows: {', '.join(src)}</div>"
        return legend_html(label, unit, lo, hi) + extra

    def _add_plot(self) -> Any:
        sc = self.view.scenes[self.view.selected]
        signal = self.view.signal or "effort"
        data, names = event_plot_data(sc, signal)
        label, unit, _, _ = SIGNALS[signal]
        series = [{"label": "t rel. event [s]"}] + [
            {"label": n, "stroke": STROKES[i % len(STROKES)], "width": 2}
            for i, n in enumerate(names)
        ]
        return self.server.gui.add_uplot(
            data=tuple(np.asarray(c, np.float64) for c in data),
            series=tuple(series),  # type: ignore[arg-type]
            title=f"{label} [{unit}] — {sc.data.short_id}",
            scales={"x": {"time": False}},
            aspect=1.6,
        )

    def _refresh_plot(self) -> None:
        self.plot.remove()
        with self.server.gui.add_folder("Event-aligned"):
            self.plot = self._add_plot()

    def _wire(self, labels: list[str]) -> None:
        v = self.view

        @self.frame_slider.on_update
        def _(_: Any) -> None:
            if int(self.frame_slider.value) != v.frame:
                v.show_frame(int(self.frame_slider.value))
                self.time_text.content = self._time_md()

        @self.layout.on_update
        def _(_: Any) -> None:
            v.set_layout(self.layout.value)  # type: ignore[arg-type]

        @self.selected.on_update
        def _(_: Any) -> None:
            v.set_selected(labels.index(self.selected.value))
            self._refresh_plot()

        @self.signal.on_update
        def _(_: Any) -> None:
            v.set_signal(None if self.signal.value == NO_SIGNAL else self.signal.value)
            self.legend.content = self._legend()
            self._refresh_plot()

    def _play_loop(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(1.0 / 30.0):
            now = time.monotonic()
            if not self.playing.value:
                last = now
                continue
            steps = int((now - last) * float(self.speed.value) / self.view.dt_s)
            if steps <= 0:
                continue
            last += steps * self.view.dt_s / float(self.speed.value)
            nxt = (self.view.frame + steps) % self.view.n_frames
            self.view.show_frame(nxt)
            self.frame_slider.value = nxt
            self.time_text.content = self._time_md()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def open_live(scenes: list[VariantScene], **gui_kw: Any) -> tuple[viser.ViserServer, Any]:
    """A loopback viser server (ephemeral port) showing the comparison with its GUI."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    view = ComparisonView(server, scenes)
    return server, ComparisonGui(view, **gui_kw)
