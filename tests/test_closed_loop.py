"""The Gaydon experiment end to end, the thesis's robustness cases, and other roads."""

from __future__ import annotations

import json
import subprocess
import sys
from functools import cache

import numpy as np
import pytest

from sim.experiment.closed_loop import Experiment, run
from sim.experiment.metrics import compute_metrics
from sim.experiment.scenario import load_scenario
from sim.frontends.commands import steer_max_difference


@cache
def drive(name: str, *overrides: str):
    result = run(Experiment.build(load_scenario(name, list(overrides))))
    return result, compute_metrics(result)


def test_gaydon_meets_the_tracking_targets():
    result, m = drive("gaydon")
    assert m["status"] == "finished"
    assert m["distance_m"] >= result.experiment.track.length
    assert m["cross_track_rms_m"] <= 0.05
    assert m["cross_track_max_m"] <= 0.12
    assert m["lateral_error_max_m"] <= 0.02
    assert m["switching_norm_max"] <= 0.02
    assert m["switching_norm_max"] < result.experiment.scenario["adaptation.switching_gain_max"]
    assert m["gains_within_bounds"] is True
    assert 230 <= m["sim_time_s"] <= 255
    assert m["speed_error_rms_mps"] < 0.2


@pytest.mark.parametrize("mode", ["mf", "linear", "contact"])
def test_the_car_slips_like_a_real_car_in_the_run(mode):
    """Side-slip in corner 1 against the no-slip value lr·κ: a car with real tyres carries
    β/(lr·κ) = 1 − m·lf·vx²/(L·Cr·lr) of it (0.15 at 15.8 m/s with the tyre file's rear
    Cα of 125 kN/rad); MuJoCo's plain contacts stay near the kinematic value, 1."""
    result, _ = drive("gaydon", f'tyres.mode="{mode}"', "simulation.time_limit=60")
    tr = result.trace
    arc = np.abs(tr["kappa_des"] + 0.006) < 1e-9
    assert arc.sum() > 2000
    ratio = np.mean(tr["vy"][arc] / tr["vx"][arc]) / np.mean(1.6 * tr["kappa_des"][arc])
    plant = result.experiment.plant
    if mode == "contact":
        assert 0.8 < ratio < 1.0
        return
    g, params = plant.car.geometry, plant.tyres.params
    cr = 2 * params.cornering_stiffness(float(plant.static_loads[2]))
    vx = float(np.mean(tr["vx"][arc]))
    expected = 1 - g.mass * g.lf * vx**2 / (g.wheelbase * cr * g.lr)
    assert ratio == pytest.approx(expected, rel=0.25)


def test_same_scenario_twice_gives_the_same_trace():
    a = run(Experiment.build(load_scenario("gaydon", ["simulation.time_limit=40"])))
    b = run(Experiment.build(load_scenario("gaydon", ["simulation.time_limit=40"])))
    assert a.trace.ticks == b.trace.ticks > 0
    assert a.trace.sha256() == b.trace.sha256()


def test_robustness_cases_match_the_nominal_run():
    cases = {name: drive(name) for name in ("gaydon-no-actuator", "gaydon",
                                            "gaydon-slow-actuator")}
    nominal = cases["gaydon"][1]["cross_track_rms_m"]
    for name, (result, m) in cases.items():
        assert m["status"] == "finished", name
        assert 0.8 * nominal <= m["cross_track_rms_m"] <= 1.25 * nominal, name
        limits = result.experiment.scenario["nominal_model"]
        assert m["steer_max_rad"] < limits["steer_limit"]
        rate = np.abs(np.diff(result.trace["steer_cmd"])) / 0.01
        assert rate.max() < limits["steer_rate_limit"], name
    diff = steer_max_difference(cases["gaydon"][0], [cases["gaydon-no-actuator"][0],
                                                     cases["gaydon-slow-actuator"][0]])
    assert diff < 0.01  # "virtually identical" steering


@pytest.mark.parametrize("name", ["gaydon-wet", "gaydon-split"])
def test_low_friction_gaydon_stays_on_the_road(name):
    _, m = drive(name)
    assert m["status"] == "finished"


def test_road_friction_now_changes_the_run():
    """With the Magic Formula tyre, μ scales the whole force curve (λμ), not only the
    ceiling: the wet run differs from the dry one (the scheduled tyre gave equal runs)."""
    dry, wet = drive("gaydon")[1], drive("gaydon-wet")[1]
    assert wet["trace_sha256"] != dry["trace_sha256"]
    assert wet["cross_track_rms_m"] > dry["cross_track_rms_m"]


def test_split_mu_patch_reaches_the_right_hand_wheels():
    result, _ = drive("gaydon-split")
    tr = result.trace
    front_in = (tr["s"] + 1.2 > 3400) & (tr["s"] + 1.2 < 3580)
    assert front_in.sum() > 500
    assert np.all(tr["mu_fr"][front_in] == 0.3) and np.all(tr["mu_fl"][front_in] == 1.0)
    assert np.all(tr["mu_fr"][tr["s"] < 3300] == 1.0)


def test_brands_hatch_lap():
    _, m = drive("brands-hatch")
    assert m["status"] == "finished"
    # On the Magic Formula plant (3.5 m/s², up to 30 m/s): 0.100 m RMS, 0.25 m max.
    assert m["cross_track_rms_m"] <= 0.12
    assert m["cross_track_max_m"] <= 0.40


def test_gaydon_limit_finishes_at_the_limit():
    # EMRAC holds the car at 76 % of the grip (docs/results.md: finished, ay max 3.29
    # m/s²): a regression that loses it there is a failure, not "an outcome"
    _, m = drive("gaydon-limit")
    assert m["status"] == "finished"
    assert m["lateral_accel_max_mps2"] > 2.5  # it really is a spirited run


def test_leaving_the_road_ends_the_run_with_that_status():
    # Steering limited to 1 mrad cannot take the first corner.
    result, m = drive("gaydon", "nominal_model.steer_limit=0.001")
    assert m["status"] == "left_road"
    assert result.trace.ticks < 30000
    assert m["failure_time_s"] == m["sim_time_s"] and m["failure_distance_m"] > 300


def test_a_spin_ends_the_run_at_its_onset_with_sensible_maxima():
    """A spirited profile on μ 0.3 (90 % of the grip) under EMRAC's fixed design (lqr):
    the car slides out at a corner exit. The run ends "spun" where the side-slip passes
    20°, so the maxima stay those of a car on the road (not ηxt of −d/cos Δψ across the
    path, nor a one-step spike of ay)."""
    result, m = drive("gaydon", "friction.mu=0.3", "speed.lateral_accel=3",
                      "speed.friction_fraction=0.9", "speed.v_max=25", "speed.accel=1",
                      "speed.brake=1.5", "controller=lqr")
    assert m["status"] == "spun"
    assert m["failure_time_s"] == m["sim_time_s"] and 0 < m["failure_distance_m"] < 3890
    tr = result.trace
    beta = np.abs(np.arctan2(tr["vy"], tr["vx"]))
    assert np.degrees(beta[-1]) > 20 and np.degrees(beta[:-1]).max() <= 20
    assert m["cross_track_max_m"] < 10
    assert m["lateral_accel_max_mps2"] < 1.2 * 0.3 * 9.81 * 1.05  # μ·g·(tyre's peak friction)
    # the tyres went past their peak slip angle (≈ 0.19 rad at 4 kN) on the way out
    assert m["slip_angle_max_rad"] > 0.1 and m["wheel_load_min_n"] > 0
    _, fine = drive("gaydon")
    assert fine["failure_time_s"] is None and fine["failure_distance_m"] is None
    assert 0.005 < fine["slip_angle_max_rad"] < 0.05  # the thesis's gentle run: linear range
    assert fine["wheel_load_min_n"] > 2500


def test_emrac_sim_run_with_no_arguments(tmp_path):
    out = subprocess.run([sys.executable, "-m", "sim", "run", "--quiet"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    metrics = json.loads((tmp_path / "runs" / "gaydon" / "metrics.json").read_text())
    assert metrics["status"] == "finished"
    assert (tmp_path / "runs" / "gaydon" / "run.rrd").stat().st_size > 1e5
    expected = {"scenario", "track", "controller", "status", "sim_time_s", "wall_time_s",
                "real_time_factor", "distance_m", "ticks", "cross_track_rms_m",
                "cross_track_max_m", "lateral_error_max_m", "model_error_rms",
                "heading_error_rms_rad", "steer_max_rad", "steer_rate_rms_rad_s",
                "lateral_accel_max_mps2", "speed_error_rms_mps", "switching_norm_max",
                "gains_within_bounds", "failure_time_s", "failure_distance_m",
                "slip_angle_max_rad", "wheel_load_min_n", "estimation", "gain_norm_per_lap",
                "gain_per_lap",
                "trace_sha256"}
    assert set(metrics) == expected
    assert set(metrics["model_error_rms"]) == {"vy", "rz", "eta_e", "dpsi", "delta"}
    # bit-identical to the in-process run of the same scenario
    assert metrics["trace_sha256"] == drive("gaydon")[1]["trace_sha256"]


def test_lateral_acceleration_maximum_ignores_a_one_step_spike():
    import dataclasses

    from sim.experiment.trace import SCALARS

    result, m = drive("gaydon", "simulation.time_limit=40")
    trace = dataclasses.replace(result.trace, scalars=result.trace.scalars.copy())
    trace.scalars[2000, SCALARS.index("lateral_accel")] = 70.0  # one physics step's jolt
    spiked = compute_metrics(dataclasses.replace(result, trace=trace))
    assert spiked["lateral_accel_max_mps2"] < 10  # averaged over 0.1 s: 10 ticks
    assert spiked["lateral_accel_max_mps2"] > m["lateral_accel_max_mps2"]


def test_the_controller_metrics_come_from_the_controller():
    """EMRAC's own metrics are its ``run_metrics`` of its signals; a controller that has
    none reports the defaults (``CONTROLLER_METRICS``)."""
    import dataclasses

    result, m = drive("gaydon", "simulation.time_limit=40")
    tr = result.trace
    assert m["lateral_error_max_m"] == float(np.abs(tr["ctrl_x"][:, 2]).max()) > 0
    assert m["switching_norm_max"] == float(np.abs(tr["ctrl_phi"]).max()) > 0
    xe = tr["ctrl_xe"]
    assert m["model_error_rms"] == {name: float(np.sqrt(np.mean(np.square(xe[:, i]))))
                                    for i, name in enumerate(("vy", "rz", "eta_e", "dpsi",
                                                              "delta"))}
    assert m["gains_within_bounds"] is True
    # gains beyond their bounds: the controller's check, on the trace's own speeds
    rows = result.trace.controller_rows.copy()
    rows[100, _slice(result.trace, "delta_K")] = 1e3  # one tick far out
    beyond = compute_metrics(dataclasses.replace(
        result, trace=dataclasses.replace(result.trace, controller_rows=rows)))
    assert beyond["gains_within_bounds"] is False
    _, pursuit = drive("gaydon", 'controller="pure-pursuit"', "simulation.time_limit=20")
    assert pursuit["lateral_error_max_m"] == 0.0 and pursuit["switching_norm_max"] == 0.0
    assert pursuit["gains_within_bounds"] is True
    assert pursuit["model_error_rms"] == dict.fromkeys(("vy", "rz", "eta_e", "dpsi", "delta"),
                                                       0.0)


def _slice(trace, name: str) -> slice:
    from emrac.interface import record_slices

    return record_slices(trace.shapes)[name]
