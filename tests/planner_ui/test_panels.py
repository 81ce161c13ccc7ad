"""Panel content: best values marked per row, heatmap grid parsing, colour ramp, job picker."""

from __future__ import annotations

import math

import numpy as np

from planner_ui.panels import (
    best_index,
    heatmap_cells,
    heatmap_html,
    job_picker_markdown,
    metric_table_html,
    quantised_rgb,
    ramp_rgb,
)


def test_best_value_marked_min_and_max_with_ties() -> None:
    assert best_index([3.0, 1.0, 2.0], "min") == {1}
    assert best_index([0.5, 0.9, 0.9], "max") == {1, 2}  # ties both marked
    assert best_index([2.0, 2.0], "min") == set()  # all equal: nothing stands out
    assert best_index([None, 4.0], "min") == set()  # one number is no comparison


def test_metric_table_marks_each_rows_best_column() -> None:
    a = {"phys/success": True, "ergo/reba_peak": 7, "phys/work_kj": 1.25,
         "ergo/required_strength_sustained_peak": 0.93}  # fmt: skip
    b = {"phys/success": False, "ergo/reba_peak": 5, "phys/work_kj": float("nan"),
         "ergo/required_strength_sustained_peak": 1.4}  # fmt: skip
    out = metric_table_html([("A", a), ("B", b)])
    rows = {r.split("</td>")[0].split("<td>")[-1]: r for r in out.split("<tr>")[2:]}
    assert "yes ★" in rows["SR / executable"] and "no" in rows["SR / executable"]
    reba = rows["REBA peak [-]"]
    assert reba.index("7</td>") < reba.index("5 ★")  # B (second column) has the lower REBA
    assert "1.25</td>" in rows["work [kJ]"] and "★" not in rows["work [kJ]"]  # NaN is no value
    need = rows["strength needed, held [× 50th pct]"]
    assert need.index("0.93 ★") < need.index("1.4</td>")  # A needs less of the worker


def test_heatmap_cells_from_sweep_grid() -> None:
    grid = {
        "cells": [
            {"params": {"object.mass_kg": 5.0, "object.friction": 0.5}, "success_rate": 1.0},
            {"params": {"object.mass_kg": 5.0, "object.friction": 0.9}, "success_rate": 1.0},
            {"object.mass_kg": 25.0, "object.friction": 0.5, "feasible": False},
        ]
    }
    masses, frics, sr = heatmap_cells(grid)
    assert masses == [5.0, 25.0] and frics == [0.5, 0.9]
    assert sr[0].tolist() == [1.0, 1.0] and sr[1, 0] == 0.0 and math.isnan(sr[1, 1])
    html = heatmap_html(grid)
    assert html.count("<td") == 4 and "1.00" in html and "0.00" in html and "–" in html
    assert "No mass × friction sweep" in heatmap_html(None)
    assert heatmap_cells({"cells": [{"x": 1}]}) is None


def test_heatmap_shows_the_strength_each_cell_needs() -> None:
    grid = {
        "cells": [
            {"mass_kg": 8.0, "friction": 0.8, "success_rate": 1.0,
             "required_strength_held": 0.62, "required_strength_joint": "r_shoulder_add"},
            {"mass_kg": 24.0, "friction": 0.8, "success_rate": 0.0,
             "required_strength_held": 1.4, "required_strength_joint": "l_shoulder_add"},
            {"mass_kg": 24.0, "friction": 1.2, "success_rate": 0.5, "required_strength_held": None},
        ]
    }  # fmt: skip
    html = heatmap_html(grid)
    cells = html.split("<td")[1:]
    assert len(cells) == 4  # 2 masses × 2 frictions, (8 kg, 1.2) not swept
    assert "0.62×" in cells[0] and "class='need'" in cells[0] and "over" not in cells[0]
    assert "1.40×" in cells[2] and "class='need over'" in cells[2]
    assert "title='strength needed, held 0.5 s: 1.40 × l_shoulder_add'" in cells[2]
    assert "×" not in cells[3].split("</td>")[0] and "0.50" in cells[3]  # not recorded: rate only
    assert "strength needed" in html.split("</table>")[1]
    # an envelope without required strength reads as before
    plain = heatmap_html({"cells": [{"mass_kg": 8.0, "friction": 0.8, "success_rate": 1.0}]})
    assert "need" not in plain and "strength" not in plain


def test_ramp_endpoints_and_quantisation() -> None:
    assert ramp_rgb(0.0) == (48, 18, 160) and ramp_rgb(1.0) == (250, 240, 30)
    assert ramp_rgb(float("nan")) == ramp_rgb(0.0) and ramp_rgb(7.0) == ramp_rgb(1.0)
    # 16 levels on [0, 100]: 50.0 and 51.0 fall in the same bin (bin width 6.67)
    assert quantised_rgb(50.0, 0.0, 100.0) == quantised_rgb(51.0, 0.0, 100.0)
    assert quantised_rgb(0.0, 0.0, 100.0) != quantised_rgb(100.0, 0.0, 100.0)
    levels = {quantised_rgb(v, 0.0, 1.0) for v in np.linspace(0, 1, 200)}
    assert len(levels) == 16


def test_job_picker_links_add_to_current_comparison() -> None:
    jobs = [{"id": "b" * 8, "spec_name": "B [x]", "method": "pd-only"}, {"id": "a" * 8}]
    md = job_picker_markdown(jobs, ["a" * 8])
    assert md.count("\n") == 0  # the current job is not offered again
    assert f"(/viewer/c/{'a' * 8},{'b' * 8}/)" in md and "B (x)" in md
