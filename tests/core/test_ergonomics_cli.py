"""`exechoi ergo ...` through a real subprocess: JSON output, exit 2 with one line per problem."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

EXECHOI = str(Path(sys.executable).parent / "exechoi")
BASE = ["--load-kg", "15", "--h-cm", "40", "--v-cm", "30", "--d-cm", "80", "--a-deg", "30",
        "--freq-per-min", "2", "--duration-h", "1.5", "--coupling", "fair"]  # fmt: skip


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([EXECHOI, "ergo", *args], capture_output=True, text=True, timeout=120)


def test_niosh_json():
    r = run("niosh", *BASE, "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    # worked in test_ergonomics_niosh: RWL 7.86001 kg, LI 1.90839
    assert doc["li"] == pytest.approx(1.90839, rel=1e-5)
    assert doc["origin"]["hm"] == pytest.approx(0.625) and doc["destination"] is None


def test_niosh_destination_outside_range_is_not_a_number():
    r = run("niosh", *BASE, "--v-dest-cm", "180", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["li"] is None and doc["in_range"] is False
    assert any("V = 180.0 cm > 175" in x for x in doc["reasons"])


@pytest.mark.parametrize(
    ("opt", "val", "needle"),
    [("--h-cm", "-5", "--h-cm: got '-5'; allowed range 0..200 cm"),
     ("--duration-h", "9", "--duration-h: got '9'; allowed range 0..8 h"),
     ("--load-kg", "abc", "--load-kg: got 'abc'; allowed range > 0..100 kg"),
     ("--coupling", "great", "--coupling: got 'great'; allowed: good, fair, poor")],
)  # fmt: skip
def test_niosh_bad_value_exits_2_with_one_line(opt, val, needle):
    args = list(BASE)
    args[args.index(opt) + 1] = val
    r = run("niosh", *args)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [needle]


def test_reba_and_rula_from_angles_file(tmp_path):
    f = tmp_path / "pose.json"
    # worked in test_ergonomics_reba_rula: REBA 8 (A 6, B 4, C 7, +1 repeated)
    f.write_text(json.dumps({"trunk_flex_deg": 45, "knee_flex_deg": 40, "upper_arm_flex_deg": 50,
                             "elbow_flex_deg": 80, "load_kg": 12, "coupling": "fair",
                             "repeated": True}))  # fmt: skip
    r = run("reba", "--angles", str(f), "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["score"] == 8 and doc["action_level"] == 3 and doc["parts"]["trunk"] == 3
    r = run("rula", "--angles", str(f), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["score"] == 7


def test_angles_file_problems_exit_2(tmp_path):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps({"trunk_flex_deg": 200, "elbow": 10}))
    r = run("reba", "--angles", str(f))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 2
    assert "trunk_flex_deg" in lines[0] and "allowed range -90..180" in lines[0]
    assert lines[1] == "--angles elbow: unknown field"


def test_niosh_composite(tmp_path):
    # the 2-task job worked in test_ergonomics_niosh: CLI = 0.76445 + 0.016288 = 0.78074
    f = tmp_path / "job.json"
    t0 = {"load_kg": 10, "h_cm": 25, "v_cm": 75, "d_cm": 25, "freq_per_min": 1, "coupling": "good"}
    t1 = dict(t0, load_kg=8, h_cm=50, freq_per_min=2)
    f.write_text(json.dumps({"duration_h": 1.0, "tasks": [t0, t1]}))
    r = run("niosh-composite", "--tasks", str(f), "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["cli"] == pytest.approx(0.78074, rel=1e-4) and doc["order"] == [1, 0]
    f.write_text(json.dumps({"duration_h": 9, "tasks": [dict(t0, load_kg=0)]}))
    r = run("niosh-composite", "--tasks", str(f))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "--tasks duration_h: input should be less than or equal to 8; allowed range 0..8",
        "--tasks tasks.0.load_kg: input should be greater than 0; allowed > 0..100",
    ]
