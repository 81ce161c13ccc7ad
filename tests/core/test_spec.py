"""Variant spec: loading, normalisation, hashing and every bad-input case of the issue."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from core.spec import SpecError, VariantSpec, anthropometry, load_spec, parse_spec, parse_spec_json

ROOT = Path(__file__).resolve().parents[2]


def nominal() -> dict:
    return yaml.safe_load((ROOT / "examples" / "lift_carry_place.yaml").read_text())


def problems(data: dict) -> list[str]:
    with pytest.raises(SpecError) as ei:
        parse_spec(data)
    return ei.value.problems


@pytest.mark.parametrize("path", sorted((ROOT / "examples").glob("*.yaml")), ids=lambda p: p.name)
def test_examples_validate(path: Path) -> None:
    spec = load_spec(path)
    assert isinstance(spec, VariantSpec)
    assert spec.execution.horizon == 300


def test_nominal_values_and_defaults() -> None:
    spec = parse_spec(nominal())
    assert spec.object.resolved_mass_kg() == 15.0
    assert spec.scene.platform.height_m == 1.0
    assert spec.task.stages == ("lift", "carry", "place")
    assert spec.execution.modules.lagbiopn is True
    assert spec.worker.resolved() == pytest.approx((1.7636, 86.36))


def test_execution_defaults_are_the_physics_that_executes_the_nominal() -> None:
    # session 8: a spec that leaves the contact physics out gets the firm-grip settings
    # (BENCHMARKS "The first nominal success"); the nominal example pins the earlier ones
    d = nominal()
    d["execution"] = {"horizon": 300}
    ex = parse_spec(d).execution
    assert (ex.cone, ex.impratio) == ("elliptic", 2.0)
    assert (ex.solver_iterations, ex.ls_iterations) == (8, 20)
    assert (ex.grip_torsion_m, ex.root_velocity_target, ex.residual_bound_bw) == (0.08, True, 0.08)
    assert ex.balance_gain == 0.0 and ex.contact_timeconst_s == 0.01
    firm = load_spec(ROOT / "examples" / "lift_carry_place_firm_grip.yaml").execution
    assert firm.model_dump(exclude={"horizon", "dt_s"}) == ex.model_dump(
        exclude={"horizon", "dt_s"}
    )
    pinned = parse_spec(nominal()).execution
    assert (pinned.cone, pinned.solver_iterations, pinned.grip_torsion_m) == ("pyramidal", 4, 0.0)
    assert (pinned.root_velocity_target, pinned.residual_bound_bw) == (False, 0.05)
    assert pinned.contact_timeconst_s == 0.02


def test_anthropometry_matches_3dsspp_table() -> None:
    assert anthropometry("female", 5) == pytest.approx((1.5144, 50.84))
    assert anthropometry("male", 95) == pytest.approx((1.8834, 125.02))
    s25, _ = anthropometry("male", 25)
    assert 1.6364 < s25 < 1.7636


def test_hash_is_stable_and_content_based() -> None:
    a = parse_spec(nominal())
    b = parse_spec(json.loads(a.canonical_json()))
    assert a.content_hash() == b.content_hash()
    d = nominal()
    d["object"]["mass_kg"] = 15.5
    assert parse_spec(d).content_hash() != a.content_hash()
    # key order does not matter
    d2 = dict(reversed(list(nominal().items())))
    assert parse_spec(d2).content_hash() == a.content_hash()


def test_the_prior_hash_ignores_only_the_optimisers_settings() -> None:
    # the distilled prior is fitted before the first BPTT step: an eval at another R, rate or
    # clip reuses it (session 18: the GPU re-distilled every prior for R = 1 after a CPU prep
    # at R = 0); everything else that can change the teacher or the physics still keys it
    a = parse_spec(nominal())
    other = a.with_execution(iterations=3, lr=1e-3, grad_clip=5.0)
    assert other.content_hash() != a.content_hash()
    assert other.prior_hash() == a.prior_hash() != a.content_hash()
    for change in ({"seed": 1}, {"dt_s": 1 / 60}, {"solver_iterations": 12}):
        assert a.with_execution(**change).prior_hash() != a.prior_hash(), change
    d = nominal()
    d["object"]["mass_kg"] = 15.5
    assert parse_spec(d).prior_hash() != a.prior_hash()


def test_frozen() -> None:
    spec = parse_spec(nominal())
    with pytest.raises(ValidationError):
        spec.object.mass_kg = 3.0  # type: ignore[misc]


def test_out_of_range_names_field_and_range() -> None:
    d = nominal()
    d["object"]["mass_kg"] = 300
    (line,) = problems(d)
    assert line.startswith("object.mass_kg: must be <= 60")
    assert "(got 300)" in line and "0.5..60" in line


def test_unknown_field() -> None:
    d = nominal()
    d["object"]["colour"] = "red"
    assert problems(d) == ["object.colour: unknown field"]


def test_wrong_type() -> None:
    d = nominal()
    d["execution"]["horizon"] = "300"
    (line,) = problems(d)
    assert line.startswith("execution.horizon:") and "integer" in line


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_nan_inf_rejected(bad: float) -> None:
    d = nominal()
    d["scene"]["floor_friction"] = bad
    (line,) = problems(d)
    assert line.startswith("scene.floor_friction: must be a finite number")


def test_nan_literal_in_json_text() -> None:
    text = json.dumps(nominal()).replace('"friction": 0.9', '"friction": NaN', 1)
    with pytest.raises(SpecError) as ei:
        parse_spec_json(text)
    assert any("finite" in p for p in ei.value.problems)


def test_huge_number_in_json_text() -> None:
    text = json.dumps(nominal()).replace('"mass_kg": 15.0', '"mass_kg": 1e400', 1)
    with pytest.raises(SpecError) as ei:
        parse_spec_json(text)
    assert ei.value.problems[0].startswith("object.mass_kg:")


def test_missing_mesh_file(tmp_path: Path) -> None:
    d = nominal()
    d["scene"]["obstacles"] = [{"kind": "mesh", "mesh": "nope.stl", "position_m": [1, 1, 0]}]
    (line,) = problems(d)
    assert line == "scene.obstacles.0.mesh: mesh file not found: nope.stl"


def test_existing_mesh_file_relative_to_spec(tmp_path: Path) -> None:
    (tmp_path / "block.stl").write_text("solid x\nendsolid x\n")
    d = nominal()
    d["scene"]["obstacles"] = [{"kind": "mesh", "mesh": "block.stl", "position_m": [1, 1, 0]}]
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(d))
    assert load_spec(tmp_path / "s.yaml").scene.obstacles[0].mesh == "block.stl"


def test_platform_overlapping_pickup() -> None:
    d = nominal()
    d["scene"]["platform"]["position_m"] = [0.8, 0.0]
    (line,) = problems(d)
    assert line.startswith("scene.platform:") and "overlaps" in line


def test_worker_either_or() -> None:
    d = nominal()
    d["worker"] = {"stature_m": 1.7}
    (line,) = problems(d)
    assert line.startswith("worker:") and "both" in line
    d["worker"] = {"stature_m": 1.7, "mass_kg": 70.0}
    assert parse_spec(d).worker.resolved() == (1.7, 70.0)


def test_density_alternative_and_its_bound() -> None:
    d = nominal()
    d["object"] = {"size_m": [0.3, 0.3, 0.3], "density_kg_m3": 500.0}
    assert parse_spec(d).object.resolved_mass_kg() == pytest.approx(13.5)
    d["object"]["density_kg_m3"] = 2900.0
    (line,) = problems(d)
    assert "must be <= 60 kg" in line


def test_trial_family_order() -> None:
    d = nominal()
    d["trial_family"]["mass_kg"] = [25, 5]
    (line,) = problems(d)
    assert line.startswith("trial_family.mass_kg:")


def test_many_problems_one_line_each() -> None:
    d = copy.deepcopy(nominal())
    d["object"]["mass_kg"] = -1
    d["task"]["technique"] = "jump"
    d["execution"]["substeps"] = 0
    got = problems(d)
    assert len(got) == 3
    assert {g.split(":")[0] for g in got} == {
        "object.mass_kg",
        "task.technique",
        "execution.substeps",
    }


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", "from core.cli import main; main()", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


def test_cli_validate_examples_ok() -> None:
    r = run_cli("validate", *map(str, sorted((ROOT / "examples").glob("*.yaml"))))
    assert r.returncode == 0, r.stderr
    assert r.stdout.count('"hash"') == len(list((ROOT / "examples").glob("*.yaml")))


def test_cli_validate_bad_exit_2(tmp_path: Path) -> None:
    d = nominal()
    d["object"]["mass_kg"] = 300
    d["extra_top"] = 1
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(d))
    r = run_cli("validate", str(p))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert any("object.mass_kg: must be <= 60.0 (got 300)" in ln for ln in lines)
    assert any("extra_top: unknown field" in ln for ln in lines)


def test_cli_help() -> None:
    r = run_cli("--help")
    assert r.returncode == 0 and "validate" in r.stdout


@pytest.mark.parametrize("name", ["\x00", "box\x00", "two\nlines", "tab\there", "del\x7f"])
def test_control_characters_in_the_name_are_rejected_naming_the_field(name: str) -> None:
    d = nominal()
    d["name"] = name
    (line,) = problems(d)
    assert line.startswith("name: must not contain control characters"), line
    assert f"U+{ord(next(c for c in name if ord(c) < 32 or ord(c) == 127)):04X}" in line


def test_printable_unicode_names_are_kept() -> None:
    d = nominal()
    d["name"] = "Kiste 25 kg — Bühne Süd, 1.40 m"
    assert parse_spec(d).name == d["name"]
