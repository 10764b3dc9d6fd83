"""Baseline controllers: their laws on simple geometry, and a short comparison."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from emrac import Emrac, Measurement, VehicleParams
from emrac.baselines import Lqr, PurePursuit, Stanley
from sim.experiment.closed_loop import Experiment, run
from sim.experiment.scenario import load_scenario

P = VehicleParams()


def test_pure_pursuit_steers_through_the_look_ahead_point():
    ctrl = PurePursuit(P, 0.01)
    # The path point 10 m ahead of the rear axle and 1 m to the left.
    m = Measurement(vx=10.0, lookahead_distance=10.0, lookahead_offset=1.0)
    for _ in range(100):  # let the rate limit settle
        u = ctrl.step(m)
    # The circle through the rear axle (0, 0) tangent to the car and (10, 1): R = (x²+y²)/2y
    radius = (10.0**2 + 1.0**2) / 2.0
    assert u == pytest.approx(math.atan(P.wheelbase / radius), rel=1e-12)


def test_stanley_on_a_pure_lateral_offset():
    ctrl = Stanley(P, 0.01, gain=1.0, softening=1.0)
    m = Measurement(vx=9.0, front_axle_offset=0.5)  # path 0.5 m to the left, aligned
    for _ in range(100):
        u = ctrl.step(m)
    assert u == pytest.approx(math.atan(1.0 * 0.5 / (1.0 + 9.0)), rel=1e-12)
    # Heading error alone is steered out one for one (and curvature fed forward).
    ctrl.reset()
    m = Measurement(vx=9.0, heading_error=0.02, path_curvature=0.01)
    for _ in range(100):
        u = ctrl.step(m)
    assert u == pytest.approx(-0.02 + math.atan(P.wheelbase * 0.01), rel=1e-12)
    assert ctrl.needs_front_axle


def test_baselines_saturate_like_emrac():
    for ctrl in (PurePursuit(P, 0.01), Stanley(P, 0.01)):
        m = Measurement(vx=10.0, lookahead_distance=5.0, lookahead_offset=50.0,
                        front_axle_offset=50.0)
        outputs = [ctrl.step(m) for _ in range(200)]
        assert max(outputs) <= P.steer_limit + 1e-15
        assert np.abs(np.diff([0.0] + outputs)).max() <= P.steer_rate_limit * 0.01 + 1e-15


def test_lqr_is_emrac_without_adaptation():
    lqr, emrac = Lqr(P), Emrac(P, adapt=False)
    m = Measurement(vx=14.0, vy=0.05, yaw_rate=0.03, steering=0.01, reference_curvature=0.01)
    for _ in range(50):
        assert lqr.step(m) == emrac.step(m)
    assert np.all(lqr.delta_gain == 0) and lqr.switching_gain == 0
    d = lqr.schedule.at(14.0)
    assert lqr.record()["K"] == pytest.approx(d["K0"])


@pytest.mark.parametrize("controller", ["lqr", "pure-pursuit", "stanley"])
def test_every_baseline_drives_gaydon_to_the_end(controller):
    result = run(Experiment.build(load_scenario("gaydon", [f"controller={controller}"])))
    assert result.status == "finished"
    assert result.experiment.controller_name == controller
    assert np.abs(result.trace["cross_track_error"]).max() < 0.5


def test_short_comparison_gives_every_row():
    out = subprocess.run([sys.executable, "-m", "sim", "compare", "--scenarios", "gaydon",
                          "--controllers", "emrac,pure-pursuit", "--json",
                          "--set", "simulation.time_limit=20"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 1, out.stderr  # the 20 s limit ends the runs early
    rows = json.loads(out.stdout)["rows"]
    assert [(r["scenario"], r["controller"]) for r in rows] == [("gaydon", "emrac"),
                                                                  ("gaydon", "pure-pursuit")]
    assert all(r["ticks"] == 2001 for r in rows)
