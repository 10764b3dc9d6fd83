"""Faults during a run end it with a status that says why, and what it produced is kept."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from sim.experiment.closed_loop import Experiment, run
from sim.experiment.metrics import compute_metrics
from sim.experiment.saving import write_recording
from sim.experiment.scenario import load_scenario
from sim.frontends.cli import main


def _verify(path: Path) -> None:
    out = subprocess.run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify",
                          str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def _inject(exp: Experiment, at_tick: int, fault) -> None:
    """Call ``fault(plant)`` after the physics of tick ``at_tick``."""
    plant = exp.plant
    advance = plant.advance
    count = {"k": 0}

    def faulty(*args, **kwargs):
        advance(*args, **kwargs)
        count["k"] += 1
        if count["k"] == at_tick:
            fault(plant)

    plant.advance = faulty


def test_a_mujoco_warning_ends_the_run_and_keeps_its_outputs(tmp_path):
    exp = Experiment.build(load_scenario("gaydon"))

    def blow_up(plant):  # a huge (finite) hub velocity: MuJoCo warns on the next step
        plant.data.qvel[plant.model.joint("suspension_fl").dofadr[0]] = 1e12

    _inject(exp, 300, blow_up)
    result = run(exp)
    assert result.status == "mujoco_warning"
    assert any("QVEL" in m for m in result.messages)
    assert 300 <= result.trace.ticks <= 302
    m = compute_metrics(result)
    assert m["status"] == "mujoco_warning" and math.isfinite(m["cross_track_rms_m"])
    path = tmp_path / "w.rrd"
    write_recording(path, [("gaydon", result)])
    _verify(path)


def test_a_non_finite_state_ends_the_run(monkeypatch):
    exp = Experiment.build(load_scenario("gaydon"))
    state = exp.plant.state
    calls = {"k": 0}

    def poisoned():
        calls["k"] += 1
        st = state()
        return tuple(st._replace(yaw_rate=math.inf) if calls["k"] > 200 else st)

    monkeypatch.setattr(exp.plant, "read_state", poisoned)  # what the closed loop reads
    result = run(exp)
    assert result.status == "non_finite"
    assert result.trace.ticks == 200


def test_a_stalled_car_ends_the_run():
    sc = load_scenario("gaydon", ["speed.v_max=0.5", "speed.v_start=0.5",
                                  "simulation.stall_time=2.0"])
    result = run(Experiment.build(sc))
    assert result.status == "stalled"
    assert 2.0 <= result.sim_time <= 3.0


def test_an_early_end_exits_1_with_valid_outputs(tmp_path, capsys):
    rrd, metrics = tmp_path / "r.rrd", tmp_path / "m.json"
    rc = main(["run", "--set", "nominal_model.steer_limit=0.001", "--rrd", str(rrd),
               "--metrics", str(metrics), "--quiet"])
    assert rc == 1
    m = json.loads(metrics.read_text())
    assert m["status"] == "left_road" and m["ticks"] > 100
    _verify(rrd)


def test_an_existing_output_is_replaced_only_when_complete(tmp_path, monkeypatch):
    metrics = tmp_path / "m.json"
    metrics.write_text('{"old": true}')
    import sim.frontends.commands

    def fail(*_a, **_k):
        raise RuntimeError("the run crashed")

    monkeypatch.setattr(sim.frontends.commands, "run", fail)
    with pytest.raises(RuntimeError):
        main(["run", "--metrics", str(metrics), "--no-record", "--quiet"])
    assert json.loads(metrics.read_text()) == {"old": True}
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]
