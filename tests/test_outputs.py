"""Nothing lost on the user's side: a run folder keeps the most complete run's files, every
run folder holds its metrics and trace, a full disk is one line, Ctrl-C ends a pool's runs
at their next tick, and every metric is the trace's own figure (computed here, in numpy,
apart from ``sim.experiment.metrics``)."""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import sim.frontends.commands
from sim.experiment.saving import outcome_folder
from sim.frontends.cli import main

SHORT = ["--set", "simulation.time_limit=5"]


def _short_track(path: Path) -> Path:
    """80 m straight and a 45° bend of 40 m radius: an open road Gaydon's profile
    finishes in about 14 s."""
    pts = [(float(i), 0.0) for i in range(80)]
    pts += [(80 + 40 * math.sin(a), -40 * (1 - math.cos(a)))
            for a in np.linspace(0, math.pi / 4, 32)]
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" +
                    "".join(f"{x:.3f},{y:.3f},3.5,3.5\n" for x, y in pts))
    return path


def _one_line(err: str) -> str:
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


def _interrupt_at(real_run, tick: int):
    """``run`` whose controller, at its ``tick``-th step, sends this process a real SIGINT
    (a Ctrl-C from inside the run, at a known tick)."""
    def run(exp, **kwargs):
        step, count = exp.controller.step, [0]

        def step_then_ctrl_c(m):
            count[0] += 1
            if count[0] == tick:
                os.kill(os.getpid(), signal.SIGINT)
            return step(m)

        exp.controller.step = step_then_ctrl_c
        return real_run(exp, **kwargs)

    return run


def test_an_interrupted_run_leaves_the_finished_runs_files_byte_identical(
        tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    _short_track(tmp_path / "short.csv")
    assert main(["run", "--track", "short.csv", "--quiet"]) == 0
    folder = Path("runs") / "gaydon-short"
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert sorted(before) == ["metrics.json", "run.rrd", "trace.parquet"]
    assert json.loads(before["metrics.json"])["status"] == "finished"
    capsys.readouterr()
    monkeypatch.setattr(sim.frontends.commands, "run",
                        _interrupt_at(sim.frontends.commands.run, 200))
    assert main(["run", "--track", "short.csv", "--quiet"]) == 130
    assert _one_line(capsys.readouterr().err) == (
        "emrac-sim: this run ended interrupted: its outputs are in "
        "runs/gaydon-short.interrupted/; runs/gaydon-short/ keeps the finished run's")
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    aside = Path("runs") / "gaydon-short.interrupted"
    assert sorted(p.name for p in aside.iterdir()) == \
        ["metrics.json", "run.rrd", "trace.parquet"]
    metrics = json.loads((aside / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["ticks"] == 200


@pytest.mark.parametrize(("kept", "new", "moved"), [
    (None, "interrupted", False),       # an empty folder takes any run
    ("finished", "interrupted", True),  # never a cut run over a finished one
    ("left_road", "interrupted", True),  # nor over any run that ended
    ("finished", "left_road", True),    # a run that failed never over a finished one
    ("finished", "time_limit", True),
    ("left_road", "spun", False),       # ended runs replace each other
    ("left_road", "finished", False),   # a finished run replaces any
    ("interrupted", "finished", False),
    ("interrupted", "interrupted", False),
])
def test_a_run_folder_keeps_the_most_complete_run(tmp_path, kept, new, moved):
    folder = tmp_path / "gaydon"
    folder.mkdir()
    if kept is not None:
        (folder / "metrics.json").write_text(json.dumps({"status": kept}))
    target = outcome_folder(folder, new)
    assert target == (tmp_path / f"gaydon.{new}" if moved else folder)


def test_no_record_keeps_the_metrics_and_the_trace(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", *SHORT, "--no-record"]) == 1  # time_limit: ended early
    out = capsys.readouterr().out
    (folder,) = (tmp_path / "runs").iterdir()
    assert sorted(p.name for p in folder.iterdir()) == ["metrics.json", "trace.parquet"]
    assert json.loads((folder / "metrics.json").read_text())["ticks"] == 501
    assert pq.read_table(folder / "trace.parquet").num_rows == 501
    assert f"metrics:   runs/{folder.name}/metrics.json" in out
    assert "recording:" not in out


def test_no_trace_drops_only_the_trace(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", *SHORT, "--no-record", "--no-trace", "--quiet"]) == 1
    (folder,) = (tmp_path / "runs").iterdir()
    assert sorted(p.name for p in folder.iterdir()) == ["metrics.json"]


def test_the_help_says_what_each_output_flag_writes(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "write no recording (run.rrd); the run folder still gets metrics.json and " \
           "trace.parquet" in text
    assert "runs/<scenario>[-<track>][-<controller>][-<hash>]/ with metrics.json, " \
           "trace.parquet and run.rrd" in text
    assert "with --metrics or --rrd no run folder is made" in text


@contextlib.contextmanager
def _full_folder(tmp_path: Path):
    """A folder on a real 200 kB file system where the machine lets us mount one; else a
    folder whose files are /dev/full, which fails every write with ENOSPC (the same
    writer, the same error)."""
    folder = tmp_path / "full"
    folder.mkdir()
    mounted = os.geteuid() == 0 and subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(folder)],
        capture_output=True).returncode == 0
    try:
        yield folder, mounted
    finally:
        if mounted:
            subprocess.run(["umount", str(folder)], capture_output=True)


def test_a_full_disk_under_the_recording_is_one_line(tmp_path, capfd, monkeypatch):
    with _full_folder(tmp_path) as (folder, mounted):
        if not mounted:
            import sim.experiment.output

            real = sim.experiment.output.tempfile.mkstemp

            def on_dev_full(*args, **kwargs):
                fd, name = real(*args, **kwargs)
                os.unlink(name)
                os.symlink("/dev/full", name)
                return fd, name

            monkeypatch.setattr(sim.experiment.output.tempfile, "mkstemp", on_dev_full)
        rrd, metrics = folder / "run.rrd", tmp_path / "metrics.json"
        code = main(["run", *SHORT, "--rrd", str(rrd), "--metrics", str(metrics), "--quiet"])
        err = capfd.readouterr().err  # the file descriptor: Rerun's Rust logs land there
        assert code == 1
        assert _one_line(err) == (f"emrac-sim: error: cannot write the recording {rrd} "
                                  f"({os.strerror(errno.ENOSPC)}); kept {metrics}")
        assert list(folder.iterdir()) == []  # no partial file left
    assert json.loads(metrics.read_text())["ticks"] == 501


# -- Ctrl-C in a pool: counted in ticks after the interrupt, not in seconds -------------

INTERRUPTING = '''
import os, signal


class Interrupting:
    """Steers to the path's curvature; presses Ctrl-C at its 100th step, as a terminal
    does (to the whole process group: the command and its workers)."""

    def reset(self):
        self.count = 0

    def step(self, m):
        self.count += 1
        if self.count == 100:
            os.killpg(os.getpgrp(), signal.SIGINT)
        return 2.8 * m.path_curvature - 0.5 * (
            m.heading_error - m.lookahead_offset / m.lookahead_distance)
'''


def _run_in_own_group(args: list[str], cwd: Path):
    return subprocess.run([sys.executable, "-m", "sim", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=600, start_new_session=True)


def test_ctrl_c_in_a_compare_ends_the_run_at_once_and_starts_no_other(tmp_path):
    (tmp_path / "interrupting.py").write_text(INTERRUPTING)
    out = _run_in_own_group(["compare", "--json", "--jobs", "1", "--scenarios", "gaydon",
                             "--controllers", "interrupting.py:Interrupting,lqr,stanley"],
                            tmp_path)
    assert out.returncode == 130, out.stderr
    rows = json.loads(out.stdout)["rows"]
    # the interrupted run took one tick after its Ctrl-C (the tick it was pressed in is
    # recorded); the two runs queued behind it never began
    assert [(r["controller"], r["status"], r["ticks"]) for r in rows] == \
        [("Interrupting", "interrupted", 100)]
    assert "interrupted: 1 of 3 runs ended" in out.stderr
    assert "Traceback" not in out.stderr


def test_ctrl_c_in_a_sweep_ends_the_case_at_once_and_keeps_the_finished_rows(tmp_path):
    (tmp_path / "interrupting.py").write_text(INTERRUPTING)
    _short_track(tmp_path / "short.csv")
    (tmp_path / "spec.toml").write_text(textwrap.dedent("""\
        name = "cut"
        scenario = "gaydon"
        controllers = ["lqr", "interrupting.py:Interrupting"]
        [set]
        "track.name" = "short.csv"
        [axes]
        "speed.v_max" = [12.0, 13.0]
        """))
    out = _run_in_own_group(["sweep", "spec.toml", "--jobs", "1", "--json"], tmp_path)
    assert out.returncode == 130, out.stderr
    rows = pq.read_table(tmp_path / "runs" / "sweeps" / "cut" / "results.parquet").to_pylist()
    # cases run in order: lqr at 12 m/s finished and is kept; the interrupting case stopped
    # in its tick and is not a result; the two behind it never began
    assert [(r["controller"], r["speed.v_max"], r["status"]) for r in rows] == \
        [("lqr", 12.0, "finished")]
    assert "Traceback" not in out.stderr


# -- every metric, from the trace, in numpy ----------------------------------------------

@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("metrics")
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        _short_track(folder / "short.csv")  # a straight and a bend: every figure non-zero
        assert main(["run", "--track", "short.csv", "--quiet"]) == 0
    finally:
        os.chdir(cwd)
    (run,) = (folder / "runs").iterdir()
    metrics = json.loads((run / "metrics.json").read_text())
    table = pq.read_table(run / "trace.parquet")
    return metrics, {name: np.asarray(table.column(name).to_pylist())
                     for name in table.column_names}, run


def _rms(a) -> float:
    return math.sqrt(sum(float(v) ** 2 for v in a) / len(a))


def test_every_metric_is_the_traces_own_figure(short_run):
    m, t, _ = short_run
    period = 0.01
    ticks = len(t["time"])
    assert m["ticks"] == ticks > 1000
    assert m["sim_time_s"] == pytest.approx(ticks * period, rel=1e-12)
    close = {"rel": 1e-12, "abs": 1e-15}
    assert m["cross_track_rms_m"] == pytest.approx(_rms(t["cross_track_error"]), **close)
    assert m["cross_track_max_m"] == pytest.approx(max(abs(t["cross_track_error"])), **close)
    assert m["heading_error_rms_rad"] == pytest.approx(_rms(t["heading_error"]), **close)
    steer = t["steer_applied"]
    assert m["steer_max_rad"] == pytest.approx(max(abs(steer)), **close)
    rates = [(b - a) / period for a, b in zip(steer[:-1], steer[1:], strict=True)]
    assert m["steer_rate_rms_rad_s"] == pytest.approx(_rms(rates), rel=1e-9)
    ay, n = t["lateral_accel"], 10  # its 0.1 s moving average
    sums = np.concatenate([[0.0], np.cumsum(ay)])
    assert m["lateral_accel_max_mps2"] == pytest.approx(
        max(abs((sums[n:] - sums[:-n]) / n)), rel=1e-9)
    assert m["speed_error_rms_mps"] == pytest.approx(_rms(t["vx"] - t["speed_des"]), **close)
    wheels = ("fl", "fr", "rl", "rr")
    alpha = np.stack([t[f"tyre_alpha_{w}"] for w in wheels])
    assert m["slip_angle_max_rad"] == pytest.approx(np.abs(alpha).max(), **close)
    loads = np.stack([t[f"tyre_fz_{w}"] for w in wheels])
    assert m["wheel_load_min_n"] == pytest.approx(loads.min(), **close)
    # EMRAC's own: ηe = x[2], the model-following error xe = xm − x per state, ‖φN‖
    x = np.stack([t[f"ctrl_x_{i}"] for i in range(5)], axis=1)
    xm = np.stack([t[f"ctrl_xm_{i}"] for i in range(5)], axis=1)
    assert m["lateral_error_max_m"] == pytest.approx(np.abs(x[:, 2]).max(), **close)
    for i, state in enumerate(("vy", "rz", "eta_e", "dpsi", "delta")):
        assert m["model_error_rms"][state] == pytest.approx(_rms(xm[:, i] - x[:, i]),
                                                            rel=1e-9, abs=1e-15), state
    assert m["switching_norm_max"] == pytest.approx(np.abs(t["ctrl_phi"]).max(), **close)
    assert m["failure_time_s"] is None and m["status"] == "finished"
    assert m["cross_track_rms_m"] > 0.01 and m["lateral_accel_max_mps2"] > 1.0  # it cornered


# -- names a user types: a one-letter slip gets a suggestion ------------------------------

SPEC = """\
name = "s"
scenario = "gaydon"
controllers = ["lqr"]
[axes]
"friction.mu" = [0.8, 1.0]
"""


@pytest.mark.parametrize(("args", "expected"), [
    (["run", "gaydn"], "did you mean 'gaydon'?"),
    (["run", "--track", "monzza"], "did you mean 'monza'?"),
    (["run", "--controller", "stanly"], "did you mean 'stanley'?"),
    (["compare", "--scenarios", "gaydon-wett"], "did you mean 'gaydon-wet'?"),
])
def test_a_mistyped_name_gets_a_suggestion(tmp_path, monkeypatch, capsys, args, expected):
    monkeypatch.chdir(tmp_path)
    assert main([*args, "--quiet"] if args[0] == "run" else args) == 2
    assert expected in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "runs").exists()


HEADING = """
class Heading:
    def __init__(self, gain=0.5, lookahead_weight=1.0, period=0.01):
        self.gain = gain

    def reset(self):
        pass

    def step(self, m):
        return 2.8 * m.path_curvature - self.gain * m.heading_error
"""


def test_a_mistyped_controller_option_lists_the_allowed_ones(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "heading.py").write_text(HEADING)
    assert main(["run", "--controller", "heading.py:Heading", "--set",
                 "controller_options.gainn=1", "--quiet"]) == 2
    # the injected period is the runner's, not an option to offer
    assert _one_line(capsys.readouterr().err) == (
        "emrac-sim: error: controller_options: heading.py:Heading has no option 'gainn' "
        "(did you mean 'gain'?); its options: gain, lookahead_weight")


def test_a_mistyped_sweep_key_gets_a_suggestion(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SPEC.replace("friction.mu", "friction.muu"))
    assert main(["sweep", str(tmp_path / "s.toml")]) == 2
    assert "did you mean 'friction.mu'?" in _one_line(capsys.readouterr().err)


def test_a_mistyped_metric_gets_a_suggestion_and_the_list(tmp_path, capsys):
    import pyarrow as pa

    table = tmp_path / "results.parquet"
    pq.write_table(pa.Table.from_pylist([
        {"case": i, "friction.mu": mu, "speed.v_max": v, "controller": "lqr",
         "status": "finished", "cross_track_rms_m": 0.1, "steer_max_rad": 0.2}
        for i, (mu, v) in enumerate([(0.8, 15.0), (1.0, 15.0), (0.8, 18.0), (1.0, 18.0)])]),
        table)
    assert main(["map", str(table), "--x", "friction.mu", "--y", "speed.v_max",
                 "--metric", "cross_track_rms"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "did you mean 'cross_track_rms_m'?" in line
    assert "its metrics: " in line and "steer_max_rad" in line
    assert main(["map", str(table), "--x", "friction.m", "--y", "speed.v_max"]) == 2
    assert "did you mean 'friction.mu'?" in _one_line(capsys.readouterr().err)


def test_a_missing_table_is_said_as_missing(tmp_path, capsys):
    missing = tmp_path / "nope" / "results.parquet"
    assert main(["map", str(missing), "--x", "a", "--y", "b"]) == 2
    assert _one_line(capsys.readouterr().err) == \
        f"emrac-sim: error: {missing}: no such file (a sweep writes OUT/results.parquet)"


# -- Ctrl-C while the program starts: from the first line of sim/__init__.py ----------------

# A real SIGINT, sent from the first import sim/__init__.py makes after installing its
# handler: prepended to each program below.
# The child starts with Python's own Ctrl-C handler whatever it inherits: a shell's
# background job starts with SIGINT ignored, and Python then keeps it ignored.
SIGINT_AT_SIM_IMPORT = ("import builtins, os, signal, sys\n"
                        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
                        "real = builtins.__import__\n"
                        "def hook(name, *args, **kwargs):\n"
                        "    if name == 'importlib' and "
                        "sys._getframe(1).f_globals.get('__name__') == 'sim':\n"
                        "        os.kill(os.getpid(), signal.SIGINT)\n"
                        "    return real(name, *args, **kwargs)\n"
                        "builtins.__import__ = hook\n")


def test_ctrl_c_while_sim_itself_imports_is_one_line(tmp_path):
    # (a Ctrl-C there gave a traceback)
    code = (SIGINT_AT_SIM_IMPORT + "sys.argv = ['emrac-sim', 'run']\n"
            "import sim.__main__ as entry\n"
            "sys.exit(entry.main())\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 130, out.stderr
    assert _one_line(out.stderr) == "emrac-sim: interrupted before the run started"
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_while_a_library_imports_sim_reaches_it(tmp_path):
    # Not the command line: the importer gets its KeyboardInterrupt, as from any import.
    code = (SIGINT_AT_SIM_IMPORT +
            "try:\n"
            "    import sim\n"
            "except KeyboardInterrupt:\n"
            "    print('raised')\n"
            "import signal\n"
            "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert out.stdout.split() == ["raised", "True"], out.stderr


def test_ctrl_c_in_a_report_keeps_the_figures_drawn(short_run, tmp_path, monkeypatch,
                                                     capsys):
    import sim.studies.report

    folder = short_run[2]
    out = tmp_path / "report"

    def interrupted(*_args, **_kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim.studies.report, "figure_5_7", interrupted)
    assert main(["report", str(folder), "--out", str(out)]) == 130
    assert _one_line(capsys.readouterr().err) == (
        f"emrac-sim: interrupted while drawing the report; the figures written before it "
        f"are kept in {out}")
    assert sorted(p.name for p in out.iterdir()) == \
        ["fig5_3_curvature_speed.png", "fig5_6_states.png"]


def test_ctrl_c_in_identify_is_one_line(monkeypatch, capsys):
    import sim.studies.identify

    def interrupted(*_args, **_kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim.studies.identify, "identify", interrupted)
    assert main(["identify"]) == 130
    assert _one_line(capsys.readouterr().err) == (
        "emrac-sim: interrupted while measuring the car; nothing was measured to the end, "
        "so nothing is printed")
