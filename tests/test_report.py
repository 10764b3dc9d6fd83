"""``emrac-sim report``: the thesis's figures and claims from saved run folders."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from sim.frontends.cli import main
from sim.studies.reproduction import (
    CORNER_CURVATURE,
    ROBUSTNESS_CASES,
    claims,
    corners,
    high_frequency_share,
)

FIGURES = ("fig5_3_curvature_speed.png", "fig5_6_states.png", "fig5_7_path_curvature.png",
           "fig5_8_steering.png", "fig5_9_actuator_cases.png")


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def robustness_runs(tmp_path_factory):
    """The three actuator cases' run folders, as `emrac-sim robustness` writes them."""
    folder = tmp_path_factory.mktemp("work")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(folder)
        assert main(["robustness", "--quiet", "--rrd", str(folder / "cases.rrd")]) == 0
    return folder


def test_the_robustness_recording_is_at_most_1_3_single_runs(robustness_runs, tmp_path):
    single = tmp_path / "gaydon.rrd"
    assert main(["run", "--quiet", "--rrd", str(single)]) == 0
    ratio = (robustness_runs / "cases.rrd").stat().st_size / single.stat().st_size
    assert 1.0 < ratio <= 1.3, ratio


def test_report_writes_the_five_figures_and_the_index(robustness_runs, capsys, monkeypatch):
    # in a folder without runs/claims/: the claims' experiments of an earlier
    # `report --experiments` in the project's folder must not leak in
    monkeypatch.chdir(robustness_runs)
    runs = robustness_runs / "runs"
    out = robustness_runs / "report"
    assert main(["report", str(runs / "gaydon"), str(runs / "gaydon-no-actuator"),
                 str(runs / "gaydon-slow-actuator"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for name in FIGURES:
        path = out / name
        width, height = _png_size(path)
        assert width >= 800 and height >= 400, name
        assert path.stat().st_size > 30_000, name  # drawn curves, not an empty canvas
        assert f"figure:    {path}" in printed
    index = (out / "index.md").read_text()
    for name in FIGURES:
        assert f"]({name})" in index
    assert index.count("| holds |") + index.count("| does not hold |") == 7
    # Two rows checked against the Gaydon run's own trace, computed here: the figure each
    # prints and its verdict.
    import pyarrow.parquet as pq

    trace = pq.read_table(runs / "gaydon" / "trace.parquet")
    eta_max = float(np.abs(trace.column("ctrl_x_2").to_numpy()).max())
    phi_max = float(np.abs(trace.column("ctrl_phi").to_numpy()).max())
    rows = {line.split(" | ")[0].lstrip("| "): line for line in index.splitlines()
            if line.startswith("| ")}
    # the fourth cell, what decides it, needs the claims' experiments (not made here)
    decides = " needs the claims' experiments: `emrac-sim report --experiments` |"
    assert rows["ηe stays below 0.1 m"] == \
        f"| ηe stays below 0.1 m | max \\|ηe\\| {eta_max:.4f} m | " \
        f"{'holds' if eta_max < 0.1 else 'does not hold'} |" + decides
    assert rows["‖φN‖ stays ≤ 0.02"] == \
        f"| ‖φN‖ stays ≤ 0.02 | max ‖φN‖ {phi_max:.4f} rad | " \
        f"{'holds' if phi_max <= 0.02 else 'does not hold'} |" + decides


def test_report_of_one_run_says_what_is_missing(robustness_runs):
    out = robustness_runs / "one"
    # --scenario names runs/NAME under the working folder: run from the fixture's
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(robustness_runs)
        assert main(["report", "--scenario", "gaydon", "--out", str(out)]) == 0
    assert not (out / "fig5_9_actuator_cases.png").exists()
    index = (out / "index.md").read_text()
    assert "No fig. 5.9" in index and "not measured" in index


@pytest.mark.parametrize("setup", ["empty", "missing", "half"])
def test_report_fails_with_one_line_without_a_run(tmp_path, capsys, setup):
    folder = tmp_path / "nothing"
    if setup != "missing":
        folder.mkdir()
    if setup == "half":
        (folder / "metrics.json").write_text("{}")
    assert main(["report", str(folder), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(folder) in err and ("no run here" in err or "no such run folder" in err)
    assert not (tmp_path / "out").exists()  # nothing drawn


def _columns(n=3000, period=0.01):
    """A synthetic run: a right-hand corner from 5 to 15 s, the car cutting it (ηxt > 0
    at the entry, < 0 at the exit), smooth steering."""
    t = np.arange(n) * period
    kappa = np.where((t >= 5) & (t < 15), -0.01, 0.0)
    xt = np.where((t >= 5) & (t < 8), 0.05, 0.0) + np.where((t >= 12) & (t < 15), -0.05, 0.0)
    steer = 2.8 * kappa
    return {"time": t, "kappa_des": kappa, "cross_track_error": xt, "steer_applied": steer}


def test_corners_and_the_corner_cutting_claim():
    c = _columns()
    found = corners(c, 0.01)
    assert len(found) == 1 and found[0].direction == -1
    assert (found[0].start, found[0].stop) == (500, 1500)
    assert abs(found[0].peak_curvature) > CORNER_CURVATURE
    cut = [x for x in claims(c, 0.01) if "cuts corners" in x.claim][0]
    assert cut.holds is True
    c["cross_track_error"] = -c["cross_track_error"]  # running wide instead
    assert [x for x in claims(c, 0.01) if "cuts corners" in x.claim][0].holds is False


def test_high_frequency_share():
    t = np.arange(10000) * 0.01
    slow, fast = np.sin(2 * np.pi * 0.1 * t), 0.1 * np.sin(2 * np.pi * 5 * t)
    assert high_frequency_share(slow, 0.01) < 1e-6
    assert high_frequency_share(slow + fast, 0.01) == pytest.approx(0.01 / 1.01, rel=1e-3)
    assert high_frequency_share(np.ones(100), 0.01) == 0.0


def test_the_robustness_claim_compares_the_cases():
    c = _columns()
    cases = {name: dict(c) for name in ROBUSTNESS_CASES}
    same = [x for x in claims(c, 0.01, cases) if "actuator cases" in x.claim][0]
    assert same.holds is True
    cases["gaydon-slow-actuator"] = dict(c, steer_applied=c["steer_applied"] * 1.2)
    differs = [x for x in claims(c, 0.01, cases) if "actuator cases" in x.claim][0]
    assert differs.holds is False and "20.0 % of its peak" in differs.measured


def test_report_experiments_refuses_an_unwritable_out_before_any_run(robustness_runs,
                                                                    capsys, monkeypatch):
    # --out under a file: refused in one line before two minutes of experiments, and no
    # runs/claims/ folder made for them
    monkeypatch.chdir(robustness_runs)
    blocker = robustness_runs / "not-a-folder"
    blocker.write_text("")
    assert main(["report", str(robustness_runs / "runs" / "gaydon"), "--experiments",
                 "--out", str(blocker / "report")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("emrac-sim: error: --out: cannot create"), err
    assert not (robustness_runs / "runs" / "claims").exists()
