"""Bad input: every case gets one clear line naming the file, key or line, exit code 2,
no traceback, and nothing written. Loaders are fuzzed: load or InputError, nothing else."""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tracks
from sim.experiment.scenario import SCHEMA, load_scenario
from sim.experiment.scenario_text import resolved_text
from sim.frontends.cli import main
from tracks import InputError

GOOD = resolved_text(load_scenario("gaydon"))  # the complete file, every key in its table
HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n"


def _edit(text: str, section: str | None, key: str, value: str) -> str:
    """Replace (or add) ``key = value`` in ``[section]`` (None: the top level)."""
    lines = text.splitlines()
    start = 0 if section is None else lines.index(f"[{section}]") + 1
    end = next((i for i in range(start, len(lines)) if lines[i].startswith("[")), len(lines))
    for i in range(start, end):
        if lines[i].split("=")[0].strip() == key:
            lines[i] = f"{key} = {value}"
            break
    else:
        lines.insert(start, f"{key} = {value}")
    return "\n".join(lines) + "\n"


SCENARIO_CASES = [
    # (section, key, value, expected message fragments)
    (None, "lapz", "1", ["lapz", "did you mean 'laps'"]),
    ("steering", "dealy", "0.1", ["steering.dealy", "did you mean 'delay'"]),
    ("steering", "delay", '"fast"', ["steering.delay", "a number in [0, 1] s", "'fast'"]),
    ("steering", "delay", "-0.1", ["steering.delay", "[0, 1]", "-0.1"]),
    ("steering", "delay", "2.0", ["steering.delay", "[0, 1]"]),
    ("steering", "lag", "-0.04", ["steering.lag", "[0, 1]"]),
    ("friction", "mu", "0.0", ["friction.mu", "(0, 2]"]),
    ("friction", "mu", "2.5", ["friction.mu", "(0, 2]"]),
    ("simulation", "timestep", "0.0", ["simulation.timestep", "(0, 0.01]"]),
    ("simulation", "timestep", "0.003", ["simulation.timestep", "does not divide"]),
    ("simulation", "control_period", "-0.01", ["simulation.control_period"]),
    ("simulation", "control_period", "0.001", ["simulation.timestep", "longer than"]),
    ("speed", "v_max", "0.0", ["speed.v_max", "(0, 80] m/s", "found 0.0"]),
    ("lookahead", "minimum", "-1.0", ["lookahead.minimum", "(0, 500] m"]),
    ("lookahead", "minimum", "40.0", ["lookahead.minimum", "exceeds maximum"]),
    (None, "controller", '"nmpc"', ["controller", "unknown controller 'nmpc'", "file.py:Class"]),
    ("tyres", "mode", '"magic"', ["tyres.mode", "'mf'", "'linear'", "'contact'"]),
    (None, "seed", "-1", ["seed", "an integer in [0, 4294967295]", "-1"]),
    (None, "seed", "0.5", ["seed", "an integer"]),
    (None, "laps", "1.5", ["laps", "an integer"]),
    ("design", "state_weights", "[1.0, 2.0]", ["design.state_weights", "expected 5"]),
    ("nominal_model", "actuator_time_constant", "0.0",
     ["nominal_model.actuator_time_constant", "> 0 s"]),
    ("tyres", "params_file", "3", ["tyres.params_file", "a string"]),
    ("adaptation", "linear_share_low", "0.95",
     ["adaptation.linear_share_low", "must be below linear_share_high 0.9"]),
    ("adaptation", "linear_share_window", "0.0", ["adaptation.linear_share_window", "(0, 100] s"]),
    ("adaptation", "switching_share_ceiling", "1.5",
     ["adaptation.switching_share_ceiling", "must be above switching_share_falloff 1.6"]),
    ("adaptation", "switching_share_falloff", "0.85",
     ["adaptation.switching_share_falloff", "must be above linear_share_high 0.9"]),
    ("lookahead", "direction", '"ahead"', ["lookahead.direction", "rear-axle"]),
]


@pytest.mark.parametrize("section,key,value,fragments", SCENARIO_CASES)
def test_bad_scenario_values(tmp_path, capsys, section, key, value, fragments):
    path = tmp_path / "bad.toml"
    path.write_text(_edit(GOOD, section, key, value))
    assert main(["run", str(path), "--no-record", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err
    for fragment in fragments:
        assert fragment in err


def _run_case(tmp_path, capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("emrac-sim: error: ")
    assert "Traceback" not in err
    return err


def test_laps_on_an_open_track(tmp_path, capsys):
    path = tmp_path / "laps.toml"
    path.write_text(_edit(GOOD, None, "laps", "3"))
    err = _run_case(tmp_path, capsys, ["run", str(path), "--no-record"])
    assert "laps" in err and "open track" in err


def test_invalid_toml_syntax(tmp_path, capsys):
    path = tmp_path / "syntax.toml"
    path.write_text("name = \n[steering\n")
    err = _run_case(tmp_path, capsys, ["run", str(path), "--no-record"])
    assert "invalid TOML" in err and "line" in err


def test_missing_and_unknown_scenarios(tmp_path, capsys):
    err = _run_case(tmp_path, capsys, ["run", str(tmp_path / "nope.toml"), "--no-record"])
    assert "nope.toml" in err and "no such scenario file" in err
    err = _run_case(tmp_path, capsys, ["run", "gaydn", "--no-record"])
    assert "did you mean 'gaydon'" in err and "brands-hatch" in err


def test_scenario_with_a_bad_table_and_patch(tmp_path, capsys):
    path = tmp_path / "t.toml"
    path.write_text(GOOD.replace("[steering]", "steering = 5\n[steering_old]"))
    err = _run_case(tmp_path, capsys, ["run", str(path), "--no-record"])
    assert "steering" in err
    path.write_text(re.sub(r"^patches = \[\].*\n", "", GOOD, flags=re.M)
                    + "\n[[friction.patches]]\ns_start = 100.0\ns_end = 50.0\nmu = 0.5\n")
    err = _run_case(tmp_path, capsys, ["run", str(path), "--no-record"])
    assert "friction.patches[0].s_end" in err and "greater than s_start" in err


def _csv(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


CSV_CASES = [
    ("missing.csv", None, "no such file", None),
    ("header.csv", "x,y,w1,w2\n" + "".join(f"{i},0,5,5\n" for i in range(20)),
     "wrong header", 1),
    ("nonnum.csv", HEADER + "".join(f"{i},0,5,5\n" for i in range(20)) + "1,two,5,5\n",
     "non-numeric", 22),
    ("inf.csv", HEADER + "".join(f"{i},0,5,5\n" for i in range(20)) + "inf,1,5,5\n",
     "non-finite", 22),
    ("few.csv", HEADER + "".join(f"{i},0,5,5\n" for i in range(4)), "at least 10", None),
    ("repeat.csv", HEADER + "".join(f"{i},0,5,5\n" for i in range(20)) + "19,0,5,5\n",
     "repeats", 22),
    ("tiny.csv", HEADER + "".join(f"{3*math.cos(a/6.4)},{3*math.sin(a/6.4)},2,2\n"
                                  for a in range(40)), "more than the car can steer", None),
    ("width.csv", HEADER + "".join(f"{i},0,5,{-1 if i == 5 else 5}\n" for i in range(20)),
     "widths must be positive", 7),
]


@pytest.mark.parametrize("name,text,fragment,line", CSV_CASES)
def test_bad_track_files(tmp_path, capsys, name, text, fragment, line):
    path = tmp_path / name if text is None else _csv(tmp_path, name, text)
    err = _run_case(tmp_path, capsys, ["run", "--track", str(path), "--no-record"])
    assert fragment in err and str(path) in err
    if line is not None:
        assert f"{name}:{line}:" in err
    err = _run_case(tmp_path, capsys, ["track", str(path)])
    assert fragment in err


@pytest.mark.parametrize("text,fragment", [
    ("<mujoco><worldbody><body></mujoco>", "invalid MJCF"),
    ("<mujoco><worldbody/></mujoco>", "lacks chassis"),
])
def test_bad_model_files(tmp_path, capsys, text, fragment):
    path = tmp_path / "car.xml"
    path.write_text(text)
    err = _run_case(tmp_path, capsys, ["run", "--set", f"plant.model={json.dumps(str(path))}",
                                       "--no-record"])
    assert fragment in err and str(path) in err


@pytest.mark.parametrize("argv,fragments", [
    (["run", "--set", "steering.delay"], ["--set", "key=value"]),
    (["run", "--set", "steering.dela=0.1"], ["--set:steering.dela", "did you mean 'delay'"]),
    (["run", "--set", "steering.delay=-1"], ["--set:steering.delay", "[0, 1]"]),
    (["run", "--set", "steering=1"], ["--set:steering", "is a table"]),
    (["fly"], ["command line", "invalid choice"]),
    (["run", "--bogus"], ["command line", "--bogus"]),
    (["bench", "--ticks", "0"], ["--ticks", "≥ 1"]),
    (["compare", "--controllers", "emrac,nmpc"], ["--controllers", "'nmpc'"]),
    (["compare", "--scenarios", ""], ["--scenarios"]),
    (["track", "nowhere"], ["unknown track 'nowhere'"]),
    (["identify", "--tyre", "magic"], ["command line", "magic"]),
    # an error inside a table given on the command line blames the command line
    (["run", "--set", "friction.patches=[{s_start=10}]"],
     ["--set:friction.patches[0].s_end", "s_end must be greater"]),
    # a dotted key goes through a table: the suggestions are tables, not 'description'
    (["run", "--set", "nosection.x=1"], ["--set:nosection", "unknown key; known here: track"]),
    (["run", "--set", "tyres.params_file=\"/nonexistent.tir\""],
     ["/nonexistent.tir", "no such tyre property file"]),
])
def test_bad_command_lines(tmp_path, capsys, argv, fragments):
    err = _run_case(tmp_path, capsys, argv)
    for fragment in fragments:
        assert fragment in err
    assert "gaydon.toml" not in err and "did you mean 'description'" not in err


def test_unwritable_outputs_are_refused_before_the_run(tmp_path, capsys):
    err = _run_case(tmp_path, capsys, ["run", "--metrics", str(tmp_path / "no" / "m.json")])
    assert "--metrics" in err and "does not exist" in err
    err = _run_case(tmp_path, capsys, ["run", "--rrd", str(tmp_path)])
    assert "--rrd" in err and "is a folder" in err
    assert list(tmp_path.iterdir()) == []


def test_debug_shows_the_traceback(tmp_path):
    out = subprocess.run([sys.executable, "-m", "sim", "--debug", "run", "--set",
                          "friction.mu=9", "--no-record"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode != 0 and "Traceback" in out.stderr
    out = subprocess.run([sys.executable, "-m", "sim", "run", "--set", "friction.mu=9",
                          "--no-record"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "emrac-sim: error: --set:friction.mu: expected a number in (0, 2], found 9.0"]


def test_a_real_sigint_leaves_valid_outputs(tmp_path):
    rrd, metrics = tmp_path / "run.rrd", tmp_path / "metrics.json"
    # Five laps of Brands Hatch (~18 min simulated): Ctrl-C comes long before the finish.
    proc = subprocess.Popen([sys.executable, "-m", "sim", "run", "brands-hatch", "--set",
                             "laps=5", "--rrd", str(rrd), "--metrics", str(metrics)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # Wait for the run's own word that the loop is about to start (no clock involved).
    line = proc.stderr.readline()
    assert line.startswith("emrac-sim: running brands-hatch"), line
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    result = json.loads(metrics.read_text())
    assert result["status"] == "interrupted"
    assert 0 < result["sim_time_s"] < 1000
    verify = subprocess.run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify",
                             str(rrd)], capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json", "run.rrd"]


# -- fuzzing ---------------------------------------------------------------------------------

def _toml_value(draw_from):
    scalars = st.one_of(st.booleans(), st.integers(-10**6, 10**6),
                        st.floats(allow_nan=False, allow_infinity=False, width=32),
                        st.text(max_size=8))
    return st.one_of(scalars, st.lists(scalars, max_size=4))


KEYS = st.sampled_from(sorted(
    [f"{s}.{k}" for s, sub in SCHEMA.items() if isinstance(sub, dict) for k in sub]
    + [k for k, v in SCHEMA.items() if not isinstance(v, dict)] + ["bogus", "track.bogus"]))


def _render(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else "nan"
    if isinstance(value, list):
        return "[" + ", ".join(_render(v) for v in value) + "]"
    return str(value)


def _loads_or_says_why(path, load):
    """A fuzzed file either loads, or is refused with one line that names a file and says
    what it found (never another exception: hypothesis reports those)."""
    try:
        return load()
    except InputError as err:
        line = str(err)
        assert "\n" not in line and err.message.strip() and line.startswith(err.source), line
        assert err.source == str(path) or err.source.endswith(".toml"), line
        return None


def _round_trips(sc, path: Path) -> None:
    """A scenario that loaded is a whole one: its resolved file loads back to it."""
    shown = path.with_name("shown.toml")
    shown.write_text(resolved_text(sc))
    assert load_scenario(str(shown)).settings == sc.settings


@given(st.dictionaries(KEYS, _toml_value(None), max_size=6))
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_fuzz_scenario_loader_structured(tmp_path_factory, entries):
    tables: dict[str, list[str]] = {}
    for dotted, value in entries.items():
        section, _, key = dotted.rpartition(".")
        tables.setdefault(section, []).append(f"{key} = {_render(value)}")
    text = "\n".join(tables.pop("", [])) + "\n"
    for section, lines in tables.items():
        text += f"[{section}]\n" + "\n".join(lines) + "\n"
    path = tmp_path_factory.mktemp("fz") / "s.toml"
    path.write_text(text)
    sc = _loads_or_says_why(path, lambda: load_scenario(str(path)))
    if sc is not None:
        _round_trips(sc, path)


@given(st.text(max_size=300))
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_fuzz_scenario_loader_raw_text(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fz") / "s.toml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    sc = _loads_or_says_why(path, lambda: load_scenario(str(path)))
    if sc is not None:
        _round_trips(sc, path)


NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                   st.integers(-10**9, 10**9), st.floats(-2000, 2000))
ROW = st.tuples(NUMBER, NUMBER, NUMBER, NUMBER).map(lambda r: ",".join(map(str, r)))


@given(st.lists(ROW, max_size=40), st.sampled_from([HEADER, "", "# x,y\n"]),
       st.text(max_size=20))
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_fuzz_csv_loader(tmp_path_factory, rows, header, junk):
    path = tmp_path_factory.mktemp("fz") / "t.csv"
    path.write_text(header + "\n".join(rows) + ("\n" + junk if junk else ""))
    track = _loads_or_says_why(path, lambda: tracks.load_tumftm_csv(path))
    if track is not None:  # a track that loads is one a run can drive
        assert track.length > 0 and np.all(np.isfinite(track.x)) and \
            np.all(np.isfinite(track.curvature))
        assert np.all(track.width_left > 0) and np.all(track.width_right > 0)


@given(st.integers(10, 60), st.floats(5, 500), st.floats(0, 3), st.booleans())
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_fuzz_csv_loader_on_plausible_loops(tmp_path_factory, n, radius, noise, open_end):
    rng = np.random.default_rng(n)
    a = np.linspace(0, 2 * np.pi * (0.7 if open_end else 1.0), n, endpoint=False)
    x = radius * np.cos(a) + noise * rng.standard_normal(n)
    y = 0.6 * radius * np.sin(a) + noise * rng.standard_normal(n)
    path = tmp_path_factory.mktemp("fz") / "t.csv"
    path.write_text(HEADER + "".join(f"{p},{q},4,4\n" for p, q in zip(x, y, strict=True)))
    try:
        track = tracks.load_tumftm_csv(path, max_curvature=0.25)
    except InputError:
        return
    assert np.all(np.isfinite(track.curvature)) and track.length > 0


def test_a_relative_model_path_from_the_command_line_is_read_from_the_working_folder(
        tmp_path, capsys, monkeypatch):
    (tmp_path / "car.xml").write_text("<mujoco><worldbody><body></mujoco>")
    monkeypatch.chdir(tmp_path)
    err = _run_case(tmp_path, capsys, ["run", "--set", 'plant.model="car.xml"',
                                       "--no-record"])
    assert "car.xml: invalid MJCF" in err and "no such model file" not in err


def test_an_input_error_crosses_a_process_boundary():
    """Raised in a worker process (a sweep's or compare's pool), the error arrives whole."""
    import pickle

    from tracks import InputError
    error = pickle.loads(pickle.dumps(InputError("spec.toml", "expected a number", "axes.mu")))
    assert isinstance(error, InputError)
    assert (error.source, error.message, error.location) == ("spec.toml", "expected a number",
                                                             "axes.mu")
    assert str(error) == "spec.toml:axes.mu: expected a number"
