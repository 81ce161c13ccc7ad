"""core.runner: the one entry point (real model, real draft, real MJX) and the execute CLI."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest


@pytest.fixture(scope="module")
def nominal_spec(nominal_path):
    from core.spec import load_spec

    return load_spec(nominal_path)


@pytest.fixture(scope="module")
def draft_only(nominal_spec):
    from core import runner

    seen: list[dict] = []
    return runner.run(nominal_spec, "draft-only", progress=seen.append), seen


def test_runner_import_is_light():
    code = (
        "import sys, core.runner; assert 'jax' not in sys.modules and 'mujoco' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_draft_only_result_is_complete_and_json_safe(draft_only, nominal_spec, tmp_path):
    res, seen = draft_only
    h = nominal_spec.execution.horizon
    assert [m["stage"] for m in seen] == ["draft", "metrics"]
    assert res.arrays["qpos"].shape == (h + 1, 43) and res.arrays["tau"].shape == (h, 35)
    assert res.arrays["object_pose"].shape == (h + 1, 7)
    assert res.arrays["keypoint_pos"].shape == (h + 1, 4, 3)
    assert res.arrays["event/stance_slip_cm_s"].shape == (31,)
    m = res.metrics
    for key in ("phys/success", "phys/failure_class", "phys/penetration_max_cm",
                "phys/slip_peak_cm_s", "phys/work_kj", "phys/root_residual_peak_bw",
                "phys/root_residual_mean_bw"):  # fmt: skip
        assert key in m
    assert m["phys/work_kj"] > 0.0  # inverse-dynamics work of lifting 15 kg is positive
    # the replay's palms and feet slide a little; the peak is named by its keypoint
    assert m["phys/slip_peak_cm_s"] > 0.0 and m["phys/slip_peak_frame"] >= 0
    assert m["phys/slip_peak_contact"] in ("l_foot", "r_foot", "l_palm", "r_palm")
    s = res.settings
    for key in ("solref", "solimp", "dt_s", "substeps", "solver", "packages", "method"):
        assert key in s
    assert s["packages"]["mujoco-mjx"] == "3.17.0"
    # the gradient iterations R (none for a replay), not the solver's: both are recorded
    assert s["iterations"] == 0
    assert s["solver_iterations"] == nominal_spec.execution.solver_iterations > 0
    assert s["metrics"]["contact_dist_tol_m"] == 0.0  # how slip's realised contact was gated
    assert s["precision"] == {"requested": "float32", "physics": "float32", "nets": "float32"}
    # the backend and matmul precision: on a CPU JAX's default (full float32) is kept
    assert s["runtime"]["backend"] == "cpu" and s["runtime"]["matmul_precision"] == "default"
    # the draft's required torques: for a replay the same inverse dynamics as its tau
    req = res.arrays["required_tau"]
    assert req.shape == (h, 29)
    np.testing.assert_allclose(req, res.arrays["tau"][:, :29], rtol=1e-6, atol=1e-4)
    from core.model import build

    lim = np.asarray(build(nominal_spec).torque_limit)
    e = res.ergonomics
    assert e["ergo/required_strength_demand_peak"] == pytest.approx(
        float((np.abs(req) / lim).max()), rel=1e-6)  # fmt: skip
    assert e["ergo/required_strength_demand_peak"] == pytest.approx(
        e["ergo/strength_demand_peak"], rel=1e-5)  # fmt: skip
    doc = json.loads(json.dumps(res.to_json(), allow_nan=False))
    assert doc["metrics"]["phys/failure_class"] == m["phys/failure_class"]
    js, npz = res.save(tmp_path / "out")
    assert json.loads(js.read_text())["settings"]["method"] == "draft-only"
    with np.load(npz) as z:
        np.testing.assert_array_equal(z["qpos"], res.arrays["qpos"])


def test_matmul_precision_is_full_float32_off_cpu(monkeypatch):
    """On a GPU JAX's default float32 dot is TF32; the runner asks for full float32 there."""
    import jax

    from core import runner

    assert runner.matmul_precision_for("cpu") is None
    assert runner.matmul_precision_for("gpu") == runner.MATMUL_PRECISION == "highest"
    assert runner.matmul_precision_for("gpu", "default") is None
    assert runner.matmul_precision_for("cpu", "tensorfloat32") == "tensorfloat32"
    before = jax.config.jax_default_matmul_precision
    monkeypatch.setenv("EXECHOI_MATMUL_PRECISION", "float32")
    try:
        runner.configure_jax()
        assert jax.config.jax_default_matmul_precision == "float32"
        assert runner.runtime_settings()["matmul_precision"] == "float32"
    finally:
        jax.config.update("jax_default_matmul_precision", before)


def test_nan_metric_is_reported_as_diverged():
    from core.runner import Result

    res = Result({"phys/success": True, "phys/failure_class": "none", "phys/work_kj": float("nan")},
                 {}, {}, {"x": float("inf")}, {})  # fmt: skip
    doc = res.to_json()
    json.dumps(doc, allow_nan=False)
    assert doc["metrics"]["phys/failure_class"] == "diverged"
    assert doc["metrics"]["phys/success"] is False and doc["settings"]["x"] is None


def test_unknown_method_names_the_allowed_ones(nominal_spec):
    from core import runner

    with pytest.raises(ValueError, match="method: must be one of draft-only, pd-only, exechoi"):
        runner.run(nominal_spec, "magic")


def test_float64_without_x64_is_refused_naming_the_field(nominal_spec):
    # x64 is process-wide in JAX: a float32 worker must refuse float64, not run it in float32
    from core import runner

    spec = nominal_spec.with_execution(precision="float64")
    with pytest.raises(ValueError, match=r"execution\.precision: 'float64' needs .*JAX_ENABLE_X64"):
        runner.run(spec, "pd-only")


def test_should_stop_cancels(nominal_spec):
    from core import runner

    with pytest.raises(runner.Cancelled, match="before drafting"):
        runner.run(nominal_spec, "exechoi", should_stop=lambda: True)
    calls = []  # False at the start, True when the optimiser asks before iteration 0

    def stop() -> bool:
        calls.append(1)
        return len(calls) > 1

    with pytest.raises(runner.Cancelled, match="iteration 0"):
        runner.run(nominal_spec.with_execution(iterations=1), "exechoi", should_stop=stop)


def test_cli_execute_writes_result_and_rollout(nominal_path, tmp_path, draft_only):
    from typer.testing import CliRunner

    from core.cli import _register_all, app

    _register_all()
    out = tmp_path / "cli"
    r = CliRunner().invoke(app, ["execute", str(nominal_path), "--method", "draft-only",
                                 "--out", str(out)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert (out / "result.json").is_file() and (out / "rollout.npz").is_file()
    # CliRunner's stderr is not a terminal: each stage gets a line of its own (for logs)
    assert "draft-only: draft" in r.output and "draft-only: metrics" in r.output
    assert re.search(r"slip=[0-9.]+cm/s \((l|r)_(foot|palm) at frame [0-9]+\)", r.output), r.output
    bad = CliRunner().invoke(app, ["execute", str(nominal_path), "--method", "nope",
                                   "--out", str(out)])  # fmt: skip
    assert bad.exit_code == 2 and "--method: must be one of" in bad.output
    bad = CliRunner().invoke(app, ["execute", str(nominal_path), "--iters", "9999",
                                   "--out", str(out)])  # fmt: skip
    assert bad.exit_code == 2 and "execution.iterations" in bad.output
