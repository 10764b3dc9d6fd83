"""The command line's JSON outputs: exactly their documented keys and figures."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from sim.cli import main


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_track_gaydon_json(capsys):
    t = _json(capsys, ["track", "gaydon", "--json"])
    assert set(t) == {"name", "length_m", "closed", "x_min", "x_max", "y_min", "y_max",
                      "curvature_min", "curvature_max", "min_radius_m", "speed_min_mps",
                      "speed_max_mps", "duration_s", "lateral_accel_max_mps2"}
    assert t["name"] == "gaydon" and t["closed"] is False
    assert t["length_m"] == pytest.approx(3890, abs=10)
    assert t["x_min"] >= -1405 and t["x_max"] <= 405
    assert t["y_min"] >= -500 and t["y_max"] <= 1515
    assert t["curvature_min"] == pytest.approx(-0.015, abs=5e-4)
    assert t["curvature_max"] == pytest.approx(0.010, abs=5e-4)
    assert t["speed_min_mps"] >= 10 - 1e-9 and t["speed_max_mps"] <= 20 + 1e-9
    assert 230 <= t["duration_s"] <= 255
    assert t["lateral_accel_max_mps2"] <= 1.5 * 1.01


def test_track_of_a_csv_file(capsys):
    from tracks import data_path

    t = _json(capsys, ["track", str(data_path("Norisring.csv")), "--json"])
    assert t["closed"] is True and t["length_m"] == pytest.approx(2296, rel=0.01)
    assert t["speed_min_mps"] < 8  # hairpins


def test_identify_json(capsys):
    r = _json(capsys, ["identify", "--json"])
    assert set(r) == {"tyre", "speeds_mps", "cornering_stiffness_front_n_per_rad",
                      "cornering_stiffness_rear_n_per_rad",
                      "target_cornering_stiffness_front_n_per_rad",
                      "target_cornering_stiffness_rear_n_per_rad",
                      "understeer_gradient_deg_per_g", "friction_limit",
                      "steering_delay_configured_s", "steering_dead_time_s",
                      "steering_t63_s", "mujoco_warnings", "max_penetration_m"}
    assert r["speeds_mps"] == [10.0, 15.0, 20.0]
    assert [set(f) for f in r["friction_limit"]] == [{"mu", "lateral_accel_max_mps2"}] * 3
    assert len(r["cornering_stiffness_front_n_per_rad"]) == 3


def test_robustness_json():
    out = subprocess.run([sys.executable, "-m", "sim", "robustness", "--json", "--set",
                          "simulation.time_limit=15"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 1, out.stderr  # the 15 s limit: every case ends early
    r = json.loads(out.stdout)
    assert set(r) == {"cases", "steer_max_difference_rad"}
    assert [c["scenario"] for c in r["cases"]] == ["gaydon-no-actuator", "gaydon",
                                                   "gaydon-slow-actuator"]
    assert all(c["status"] == "time_limit" for c in r["cases"])
    assert 0 <= r["steer_max_difference_rad"] < 0.01


def test_run_on_an_imported_track_with_its_own_profile(tmp_path, capsys):
    metrics = tmp_path / "m.json"
    rc = main(["run", "--track", "norisring", "--set", "speed.lateral_accel=3",
               "--set", "speed.v_max=30", "--no-record", "--metrics", str(metrics),
               "--quiet"])
    m = json.loads(metrics.read_text())
    assert rc == 0 and m["status"] == "finished" and m["track"] == "Norisring"
    assert m["distance_m"] >= 2290
