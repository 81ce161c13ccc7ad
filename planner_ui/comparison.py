"""The comparison view: 2–6 variants in lanes or ghosted, one timeline, signal colouring."""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
import viser

from planner_ui.adapter import MjSceneAdapter
from planner_ui.panels import METRIC_ROWS, metric_value, quantised_rgb
from planner_ui.variant import SIGNALS, VariantScene

Layout = Literal["lanes", "ghost"]
LANE_GAP_M = 2.0  # lanes step along -y (the worker walks along +x)
GHOST_OPACITY = 0.35
FORCE_SCALE_M_PER_N = 1.0 / 1000.0  # a 500 N contact force is drawn 0.5 m long
MAX_VARIANTS = 6


def variant_label(sc: VariantScene) -> str:
    return f"{sc.data.spec_name[:28]} · {sc.data.method} · {sc.data.short_id}"


def _summary_line(metrics: dict[str, Any]) -> str:
    parts = []
    for keys, label, _ in METRIC_ROWS[:1] + METRIC_ROWS[4:6]:
        v = metric_value(metrics, keys)
        parts.append(f"{label.split(' [')[0]} {'–' if v is None else f'{v:.3g}'}")
    return " | ".join(parts)


class ComparisonView:
    """Scene of several variants driven by one shared time; GUI-free so recordings reuse it.

    Time is a frame index on the finest control grid (dt = min dt_s); a variant with a coarser
    grid shows its nearest earlier frame, and holds its last frame after it ends."""

    def __init__(
        self,
        server: viser.ViserServer,
        scenes: list[VariantScene],
        *,
        layout: Layout = "lanes",
        signal: str | None = "effort",
    ):
        if not 1 <= len(scenes) <= MAX_VARIANTS:
            raise ValueError(f"variants: between 1 and {MAX_VARIANTS} allowed, got {len(scenes)}")
        if signal is not None and signal not in SIGNALS:
            raise ValueError(f"signal: one of {sorted(SIGNALS)} or None, got {signal!r}")
        self.server, self.scenes = server, scenes
        self.layout: Layout = layout
        self.signal = signal
        self.selected = 0
        self.dt_s = min(sc.dt_s for sc in scenes)
        self.n_frames = max(
            math.floor((sc.frames - 1) * sc.dt_s / self.dt_s + 1e-6) + 1 for sc in scenes
        )
        self.frame = 0
        server.scene.set_up_direction("+z")
        # Shadow maps dominate software (SwiftShader) rendering; the floor tiles need none.
        server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        self.adapters = [
            MjSceneAdapter(server, sc.mj_model, self._root(i), offset_m=self._offset(i))
            for i, sc in enumerate(scenes)
        ]
        self._arrows: list[Any] = [None] * len(scenes)
        for i, sc in enumerate(scenes):
            self._add_goal(i, sc)
            server.scene.add_label(
                f"{self._root(i)}/label",
                f"{variant_label(sc)}\n{_summary_line(sc.data.metrics)}",
                position=(-0.5, 0.0, 2.05),
                anchor="bottom-left",
                font_screen_scale=0.8,
            )
        self.set_layout(layout)
        self.show_frame(0)

    def _root(self, i: int) -> str:
        return f"/variants/{self.scenes[i].data.short_id}"

    def _offset(self, i: int) -> tuple[float, float, float]:
        return (0.0, -LANE_GAP_M * i, 0.0) if self.layout == "lanes" else (0.0, 0.0, 0.0)

    def _add_goal(self, i: int, sc: VariantScene) -> None:
        scene, root = self.server.scene, self._root(i)
        scene.add_box(
            f"{root}/goal/target",
            color=(40, 200, 90),
            dimensions=sc.object_size_m,
            wireframe=True,
            position=tuple(sc.goal_pos_m),
            wxyz=tuple(sc.goal_quat),
        )
        scene.add_icosphere(
            f"{root}/goal/tolerance",
            radius=sc.goal_tol_m,
            color=(40, 200, 90),
            opacity=0.3,
            position=tuple(sc.goal_pos_m),
            cast_shadow=False,
        )

    def variant_frame(self, i: int, frame: int) -> int:
        sc = self.scenes[i]
        k = math.floor(frame * self.dt_s / sc.dt_s + 1e-6)
        return min(max(k, 0), sc.frames - 1)

    def set_layout(self, layout: Layout) -> None:
        if layout not in ("lanes", "ghost"):
            raise ValueError(f"layout: 'lanes' or 'ghost', got {layout!r}")
        self.layout = layout
        with self.server.atomic():
            for i, ad in enumerate(self.adapters):
                ad.set_offset(self._offset(i))
                ghost = layout == "ghost" and i != self.selected
                ad.set_opacity(GHOST_OPACITY if ghost else None)
        mid_y = -LANE_GAP_M * (len(self.scenes) - 1) / 2 if layout == "lanes" else 0.0
        cam = self.server.initial_camera
        n = len(self.scenes) if layout == "lanes" else 1
        cam.look_at = (1.1, mid_y, 0.6)
        cam.position = (-1.6, mid_y - 3.2 - 0.9 * n, 3.4 + 0.6 * n)

    def set_selected(self, i: int) -> None:
        self.selected = int(i)
        self.set_layout(self.layout)

    def set_signal(self, signal: str | None) -> None:
        if signal is not None and signal not in SIGNALS:
            raise ValueError(f"signal: one of {sorted(SIGNALS)} or None, got {signal!r}")
        self.signal = signal
        self.show_frame(self.frame)

    def body_colors(self, i: int, k: int) -> dict[int, tuple[int, int, int]] | None:
        if self.signal is None:
            return None
        _, _, lo, hi = SIGNALS[self.signal]
        values = self.scenes[i].body_signal[self.signal][k]
        obj = self.scenes[i].mj_model.nbody - 1
        return {b: quantised_rgb(float(v), lo, hi) for b, v in enumerate(values) if 0 < b < obj}

    def _draw_contacts(self, i: int, k: int) -> None:
        c = self.scenes[i].contacts[k]
        name = f"{self._root(i)}/contacts"
        if len(c.points_m) == 0 or not np.any(c.forces_n):
            if self._arrows[i] is not None:
                self._arrows[i].visible = False
            pts = c.points_m if len(c.points_m) else np.zeros((1, 3))
            self.server.scene.add_point_cloud(
                f"{name}_points",
                points=pts.astype(np.float32),
                colors=(230, 30, 30),
                point_size=0.03,
                visible=bool(len(c.points_m)),
            )
            return
        tips = c.points_m + c.forces_n * FORCE_SCALE_M_PER_N
        seg = np.stack([c.points_m, tips], axis=1).astype(np.float32)
        self._arrows[i] = self.server.scene.add_arrows(
            name, points=seg, colors=(230, 30, 30), shaft_radius=0.008, head_radius=0.02,
            head_length=0.04,
        )  # fmt: skip

    def show_frame(self, frame: int) -> None:
        """Pose, colour and annotate every variant at one shared frame (one atomic update)."""
        self.frame = min(max(int(frame), 0), self.n_frames - 1)
        with self.server.atomic():
            for i, (sc, ad) in enumerate(zip(self.scenes, self.adapters, strict=True)):
                k = self.variant_frame(i, self.frame)
                ad.update(sc.qpos[k])
                ad.set_body_colors(self.body_colors(i, k))
                self._draw_contacts(i, k)

    def time_s(self) -> float:
        return self.frame * self.dt_s
