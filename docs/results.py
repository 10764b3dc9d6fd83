"""Re-measure every figure of docs/results.md and rewrite it, so that no figure is stale.

    .venv/bin/python docs/results.py            # measure, write docs/results.{json,md}, print
    .venv/bin/python docs/results.py --render   # only re-render the markdown from the JSON

Each figure comes from one ``emrac-sim`` command, run in a scratch folder (nothing is
written into the project but the two files); the markdown names the command beside the
figures it gave. The measured figures go to ``docs/results.json`` and the markdown is
rendered from that file alone (``render``), which is how ``tests/test_docs.py`` checks that
``docs/results.md`` is what this script wrote. Both files are written atomically.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JSON_PATH = ROOT / "docs" / "results.json"
MD_PATH = ROOT / "docs" / "results.md"
README_PATH = ROOT / "README.md"
# the emrac-sim of the environment running this script (the project's .venv as documented)
EMRAC_SIM = Path(sys.executable).parent / "emrac-sim"
SHOWN = ".venv/bin/emrac-sim"  # how the markdown writes the commands
GRAVITY = 9.81
ROBUSTNESS_CASES = ("gaydon-no-actuator", "gaydon", "gaydon-slow-actuator")
CONTROLLERS = ("emrac", "lqr", "pure-pursuit", "stanley", "mpc")
# the disturbance scenarios: the world pushing back (docs/world.md)
WORLD_SCENARIOS = ("gaydon-crosswind", "gaydon-rough", "gaydon-loaded", "beyond-rain")
WORLD_BENCH = ("gaydon-rough", "gaydon-crosswind")  # timed against gaydon
TYRES = ("mf", "linear", "contact")
# The scenarios whose mpc rows (of the compare) give its solve time and real-time factor.
MPC_SCENARIOS = ("gaydon", "gaydon-limit", "gaydon-no-actuator", "gaydon-slow-actuator",
                 "gaydon-split", "gaydon-wet")
LANE_CHANGE_CONTROLLERS = ("emrac", "lqr", "mpc", "pure-pursuit", "stanley")
LANE_CHANGE_SPEEDS = "3:24:1"
MPC_KEYS = ("mpc_solve_ms_mean", "mpc_solve_ms_p99", "mpc_iterations_mean",
            "mpc_iterations_max", "mpc_fallbacks", "real_time_factor")


# OpenDRIVE files from the wild (tracks/data/SOURCES.txt), driven by the gaydon scenario
OPENDRIVE = {"town01_route": "town01#15,20,5,6,7", "town01_road8": "town01#8",
             "jolengatan": "jolengatan",
             "superelevation": "straight_500_superelevation_elevation_curve"}


def shipped_scenarios() -> list[str]:
    return sorted(p.stem for p in (ROOT / "sim" / "scenarios").glob("*.toml"))


def commands() -> dict[str, list[str]]:
    """What each section measures, as ``emrac-sim`` arguments."""
    out = {"track_gaydon": ["track", "gaydon", "--json"],
           "track_brandshatch": ["track", "brandshatch", "--json"],
           "tyre": ["tyre", "--json"]}
    for mode in TYRES:
        out[f"identify_{mode}"] = ["identify", "--tyre", mode, "--json"]
    out["compare"] = ["compare", "--scenarios", ",".join(shipped_scenarios()),
                      "--controllers", ",".join(CONTROLLERS), "--json"]
    for key, track in OPENDRIVE.items():
        out[f"opendrive_{key}"] = ["compare", "--scenarios", "gaydon", "--controllers", "emrac",
                                   "--set", f"track.name={track}", "--json", "--quiet"]
    for key, extra in (("lane_change", []), ("lane_change_mu05", ["--set", "friction.mu=0.5"])):
        out[key] = ["lane-change", "--standard", "3888-2", "--controllers",
                    ",".join(LANE_CHANGE_CONTROLLERS), "--speeds", LANE_CHANGE_SPEEDS,
                    *extra, "--figure", f"{key}.png", "--json"]
    out["robustness"] = ["robustness", "--json", "--quiet"]
    # the first folder is the run the claims are checked on: the nominal one
    # --experiments: the claims' experiments, from which "what decides it" is read
    out["report"] = ["report", "--scenario", "gaydon", "--scenario", "gaydon-no-actuator",
                     "--scenario", "gaydon-slow-actuator", "--out", "report", "--experiments"]
    out["bench"] = ["bench", "--ticks", "24275", "--repeats", "3", "--tyre", "mf",
                    "--against", "contact", "--json"]
    out["gym"] = ["bench", "--gym", "--ticks", "12000", "--repeats", "3", "--json"]
    out["identify_loaded"] = ["identify", "--scenario", "gaydon-loaded", "--json"]
    for name in WORLD_BENCH:
        out[f"bench_{name}"] = ["bench", "--scenario", "gaydon", "--against-scenario", name,
                                "--ticks", "5000", "--repeats", "3", "--json"]
    # sensors: the loop's cost with the EKF, and EMRAC's gains without σ and switching on
    # beyond-noise (its defaults are in the compare rows)
    out["bench_sensors"] = ["bench", "--scenario", "gaydon-sensors", "--ticks", "5000",
                            "--repeats", "3", "--json"]
    out["drift"] = ["compare", "--scenarios", "beyond-noise", "--controllers", "emrac",
                    "--set", "adaptation.leakage=0", "--set", "adaptation.switching_rate=0",
                    "--json"]
    # the same two on ideal sensors: their ΔK is the adaptation to the tyres and the bank,
    # taken out of the noisy runs' to leave what the noise did (noise_share_per_lap)
    ideal = ["--set", 'sensors.preset="ideal"', "--set", 'estimator.mode="truth"']
    out["drift_ideal"] = ["compare", "--scenarios", "beyond-noise", "--controllers", "emrac",
                          *ideal, "--json"]
    out["drift_bare_ideal"] = [*out["drift"][:-1], *ideal, "--json"]
    # the look-ahead point along the rear axle's velocity on every shipped scenario
    # (docs/emrac.md: what decides the corner-cutting claim; the default stays body)
    out["rear_axle"] = ["compare", "--scenarios", ",".join(shipped_scenarios()),
                        "--controllers", "emrac", "--set", 'lookahead.direction="rear-axle"',
                        "--json", "--quiet"]
    return out


def shown(args: list[str]) -> str:
    return " ".join([SHOWN, *map(shlex.quote, args)])


# -- measuring ------------------------------------------------------------------------------

def _run(args: list[str], cwd: Path) -> tuple[str, float]:
    t0 = time.perf_counter()
    done = subprocess.run([str(EMRAC_SIM), *args], cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 1):  # 1: a run ended early, which is a figure too
        sys.exit(f"results.py: {shown(args)} failed ({done.returncode}):\n{done.stderr}")
    return done.stdout, wall


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _tyre_peaks(curves: list[dict]) -> list[dict]:
    out = []
    for c in curves:
        if c["kind"] not in ("lateral", "longitudinal"):
            continue
        force = c["fy_n"] if c["kind"] == "lateral" else c["fx_n"]
        k = max(range(len(force)), key=lambda i: abs(force[i]))
        out.append({"kind": c["kind"], "fz_n": c["fz_n"], "peak_n": abs(force[k]),
                    "slip": abs(c["slip"][k]), "friction": abs(force[k]) / c["fz_n"]})
    return out


def _identify(r: dict) -> dict:
    keep = ("speeds_mps", "cornering_stiffness_front_n_per_rad",
            "cornering_stiffness_rear_n_per_rad", "target_cornering_stiffness_front_n_per_rad",
            "target_cornering_stiffness_rear_n_per_rad", "understeer_gradient_deg_per_g",
            "predicted_understeer_gradient_deg_per_g", "linear_range_lateral_accel_mps2",
            "tyre_peak_friction", "friction_limit", "wheel_loads_n", "load_transfer_front",
            "load_transfer_front_estimate", "yaw_rate_response_time_s", "yaw_rate_overshoot",
            "linear_model_yaw_rate_error", "parked_drift_m", "braking_stop",
            "steering_delay_configured_s", "steering_dead_time_s", "steering_t63_s",
            "mujoco_warnings")
    return {k: r[k] for k in keep}


RUN_KEYS = ("scenario", "controller", "status", "cross_track_rms_m", "cross_track_max_m",
            "lateral_error_max_m", "steer_max_rad", "steer_rate_rms_rad_s",
            "lateral_accel_max_mps2", "switching_norm_max", "slip_angle_max_rad",
            "failure_distance_m", "distance_m", "sim_time_s", "estimation",
            "gain_norm_per_lap", "gain_per_lap", "trace_sha256")


def _claims(index: str) -> list[dict]:
    """The claims table of a report's index.md: claim, measured, verdict and what
    decides it."""
    text = index[index.index("## The thesis's claims"):]
    text = text[:text.index("\n## ", 1)]
    rows = []
    for line in text.splitlines():
        if not line.startswith("| ") or line.startswith(("| claim", "| ---")):
            continue
        cells = [c.strip().replace("\\|", "|")
                 for c in line.strip("|").replace("\\|", "\0").split("|")]
        rows.append(dict(zip(("claim", "measured", "verdict", "decides"),
                             (c.replace("\0", "|") for c in cells), strict=True)))
    return rows


def measure() -> dict:
    cmds = commands()
    walls: dict[str, float] = {}
    raw: dict[str, str] = {}
    started = time.perf_counter()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    with tempfile.TemporaryDirectory(prefix="emrac-results-") as scratch:
        for key, args in cmds.items():
            print(f"results.py: {shown(args)}", file=sys.stderr, flush=True)
            raw[key], walls[key] = _run(args, Path(scratch))
        index = (Path(scratch) / "report" / "index.md").read_text(encoding="utf-8")
    data = {key: json.loads(raw[key]) for key in cmds if key != "report"}
    return {
        "measured": {
            "date": datetime.date.today().isoformat(),
            "commit": _git("rev-parse", "--short", "HEAD"),
            # the code measured: changes to the docs move no figure
            "uncommitted_changes": bool(_git("status", "--porcelain", "--untracked-files=no",
                                             "--", ".", ":!docs", ":!*.md", ":!tests")),
            "cpu": _cpu(), "cores": os.cpu_count(), "load_average_at_start": load,
            "wall_s": time.perf_counter() - started,
            "command_wall_s": walls,
        },
        "commands": {key: shown(args) for key, args in cmds.items()},
        "scenarios": shipped_scenarios(),
        "tracks": {name: data[f"track_{name}"] for name in ("gaydon", "brandshatch")},
        "tyre": _tyre_peaks(data["tyre"]["curves"]),
        "identify": {mode: _identify(data[f"identify_{mode}"]) for mode in TYRES},
        "runs": [{k: row.get(k) for k in RUN_KEYS} for row in data["compare"]["rows"]],
        "opendrive": {key: {k: data[f"opendrive_{key}"]["rows"][0].get(k)
                            for k in ("track", *RUN_KEYS)} for key in OPENDRIVE},
        "mpc_runs": [{k: row.get(k) for k in (*RUN_KEYS, *MPC_KEYS)}
                     for row in data["compare"]["rows"]
                     if row["controller"] == "mpc" and row["scenario"] in MPC_SCENARIOS],
        "lane_change": {key: data[key] for key in ("lane_change", "lane_change_mu05")},
        "robustness": {"steer_max_difference_rad": data["robustness"]["steer_max_difference_rad"],
                       "cases": [{k: row.get(k) for k in RUN_KEYS}
                                 for row in data["robustness"]["cases"]]},
        "claims": _claims(index),
        "bench": data["bench"],
        "gym": data["gym"],
        "world": _world(data),
        "bench_sensors": data["bench_sensors"],
        **{key: [{k: row.get(k) for k in RUN_KEYS} for row in data[key]["rows"]]
           for key in ("drift", "drift_ideal", "drift_bare_ideal", "rear_axle")},
    }


def _world(data: dict) -> dict:
    """The disturbances' figures: identify's crosswind test, rough roads and loaded car
    (with the empty car's loads beside), and what a disturbance costs the closed loop."""
    mf = data["identify_mf"]
    return {"crosswind": mf["crosswind"], "aero": mf["aero_parameters"],
            "rough_road": mf["rough_road"], "loaded": data["identify_loaded"]["loaded"],
            "empty": {"wheel_loads_n": mf["wheel_loads_n"],
                      "understeer_gradient_deg_per_g": mf["understeer_gradient_deg_per_g"],
                      "predicted_understeer_gradient_deg_per_g":
                          mf["predicted_understeer_gradient_deg_per_g"]},
            "bench": {name: {k: data[f"bench_{name}"][k] for k in (
                "closed_loop_steps_per_s", "against_closed_loop_steps_per_s",
                "closed_loop_speed_ratio_to_against")} for name in WORLD_BENCH}}


# -- rendering (from the figures alone) -------------------------------------------------------

def _f(value, digits: int = 4, unit: str = "") -> str:
    if value is None:
        return "–"
    return f"{value:.{digits}f}{(' ' + unit) if unit else ''}"


def _join(values, digits: int, scale: float = 1.0, sep: str = ", ") -> str:
    return sep.join("–" if v is None else f"{v * scale:.{digits}f}" for v in values)


def _outcome(run: dict | None) -> str:
    if run is None:
        return "–"
    if run["status"] == "finished":
        return _f(run["cross_track_rms_m"], 4, "m")
    where = run.get("failure_distance_m") or run.get("distance_m")
    return f"{run['status']} at {where:.0f} m" if where is not None else run["status"]


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head),
            *["| " + " | ".join(r) + " |" for r in rows]]


def _section_tracks(r: dict) -> list[str]:
    rows = []
    for name, t in r["tracks"].items():
        rows.append([f"`{name}`", f"{t['length_m']:.1f} m", "closed" if t["closed"] else "open",
                     f"{t['curvature_min']:+.4f} … {t['curvature_max']:+.4f} 1/m",
                     f"{t['min_radius_m']:.1f} m",
                     f"{t['speed_min_mps']:.1f} … {t['speed_max_mps']:.1f} m/s",
                     f"{t['duration_s']:.1f} s", f"{t['lateral_accel_max_mps2']:.2f} m/s²"])
    return [*_table(["track", "length", "", "curvature", "min radius", "profile speeds",
                     "profile time", "alat max"], rows), "",
            f"`{r['commands']['track_gaydon']}`, `{r['commands']['track_brandshatch']}`",
            "(the speed profile of each track's default scenario settings).", ""]


def _section_opendrive(r: dict) -> list[str]:
    if "opendrive" not in r:  # figures measured before these runs existed
        return []
    rows = [[f"`{OPENDRIVE[key]}`", run["status"], _f(run["distance_m"], 1, "m"),
             _f(run["cross_track_rms_m"], 4, "m"), _f(run["cross_track_max_m"], 4, "m")]
            for key, run in r["opendrive"].items()]
    return ["OpenDRIVE files from the wild",
            "([track.md](track.md#3d-roads-and-opendrive-tracksopendrivepy)), driven by the",
            "`gaydon` scenario (EMRAC):", "",
            *_table(["track", "status", "distance", "ηxt RMS", "ηxt max"], rows), "",
            f"`{r['commands']['opendrive_jolengatan']}`", "(and the same with each track).", ""]


def _section_tyre(r: dict) -> list[str]:
    rows = []
    for kind in ("lateral", "longitudinal"):
        peaks = [p for p in r["tyre"] if p["kind"] == kind]
        rows.append([kind, _join([p["fz_n"] for p in peaks], 0, 1e-3, " / ") + " kN",
                     _join([p["peak_n"] for p in peaks], 0, 1, " / ") + " N",
                     _join([p["slip"] for p in peaks], 3, 1, " / ") +
                     (" rad" if kind == "lateral" else ""),
                     _join([p["friction"] for p in peaks], 2, 1, " / ")])
    return [f"`{r['commands']['tyre']}`: the plugin's steady-state curves on a rig in",
            "MuJoCo, μ 1 (the figure is in [vehicle.md](vehicle.md)).", "",
            *_table(["slip", "load Fz", "peak force", "at slip", "peak force / Fz"], rows), ""]


def _identify_rows(r: dict) -> list[list[str]]:
    ids = [dict(r["identify"][m], mode=m) for m in TYRES]
    speeds = ", ".join(f"{v:.0f}" for v in ids[0]["speeds_mps"])

    def each(fn) -> list[str]:
        out = []
        for d in ids:
            try:
                out.append(fn(d))
            except (TypeError, KeyError):
                out.append("–")
        return out

    def cas(d):
        return ", ".join(f"{f / 1e3:.1f} / {b / 1e3:.1f}" for f, b in zip(
            d["cornering_stiffness_front_n_per_rad"], d["cornering_stiffness_rear_n_per_rad"],
            strict=True))

    def limit(d, key):
        return " / ".join("–" if x[key] is None else f"{x[key]:.2f}" for x in d["friction_limit"])

    def ideal(d):  # the linear tyre's force is capped at μ·Fz
        peak = 1.0 if d["mode"] == "linear" else d["tyre_peak_friction"]
        return " / ".join(f"{x['mu'] * GRAVITY * peak:.2f}" for x in d["friction_limit"]) + \
            (" (its cap μ·Fz)" if d["mode"] == "linear" else "")

    def grip(d):
        return ", ".join(f"{100 * x['lateral_grip_used']['front']:.0f} / "
                         f"{100 * x['lateral_grip_used']['rear']:.0f}"
                         for x in d["friction_limit"]) + " %"

    def held(d):
        return " / ".join("spins" if x["lateral_accel_fall_off_mps2"] is None
                          else f"{x['lateral_accel_fall_off_mps2']:.2f}"
                          for x in d["friction_limit"])

    def loads(d):
        w = d["wheel_loads_n"]
        return ", ".join(f"{w[k]:.0f}" for k in ("fl", "fr", "rl", "rr")) + \
            f"; sum {sum(w.values()):.0f}"

    def brake(d):
        b = d["braking_stop"]
        return ("stops" if b["stopped"] else "does not stop") + \
            (", a wheel turns back" if b["reverse_spin"] else ", no wheel turns back") + \
            f", lowest wheel load {b['min_wheel_load_n']:.0f} N"

    def linear(d):
        ay = d["linear_range_lateral_accel_mps2"]
        if d["mode"] == "contact":  # its peak on μ 1 is a let-go transient
            return f"{ay:.1f} m/s²"
        return f"{ay:.1f} m/s² ({ay / d['friction_limit'][-1]['lateral_accel_max_mps2']:.2f} " \
               "of the peak on μ 1)"

    mus = " / ".join(f"{x['mu']:g}" for x in ids[0]["friction_limit"])
    return [
        [f"axle Cα front / rear at {speeds} m/s (kN/rad)", *each(cas)],
        ["the plugin's Cα at the measured static loads (kN/rad)", *each(
            lambda d: f"{d['target_cornering_stiffness_front_n_per_rad'] / 1e3:.1f} / "
                      f"{d['target_cornering_stiffness_rear_n_per_rad'] / 1e3:.1f}")],
        [f"understeer gradient at {speeds} m/s (deg/g)",
         *each(lambda d: _join(d["understeer_gradient_deg_per_g"], 2))],
        ["single-track prediction from that Cα (deg/g)",
         *each(lambda d: f"{d['predicted_understeer_gradient_deg_per_g']:.2f}")],
        ["linear up to (front axle Cα within 10 %)", *each(linear)],
        [f"peak ay on μ {mus} (m/s²)", *each(lambda d: limit(d, "lateral_accel_max_mps2"))],
        ["μ·g × the tyre's peak friction at the static loads (m/s²)", *each(ideal)],
        ["grip used at that peak, front / rear axle", *each(grip)],
        [f"ay held at 2× the peak's steering, μ {mus} (m/s²)", *each(held)],
        ["static wheel loads fl, fr, rl, rr (N)", *each(loads)],
        ["front load transfer at 4 m/s² (estimate)", *each(
            lambda d: f"{d['load_transfer_front']:.3f} ({d['load_transfer_front_estimate']:.3f})")],
        ["step steer at 20 m/s: yaw-rate response time, overshoot", *each(
            lambda d: f"{d['yaw_rate_response_time_s']:.3f} s, "
                      f"{100 * d['yaw_rate_overshoot']:.1f} %")],
        ["yaw rate against the linear single-track model (RMS)", *each(
            lambda d: f"{100 * d['linear_model_yaw_rate_error']:.1f} %")],
        ["10 s parked on a 10 % cross-slope: drift", *each(
            lambda d: f"{1e3 * d['parked_drift_m']:.2f} mm")],
        ["full brake from 20 m/s", *each(brake)],
        ["steering: dead time, 63 % time (configured delay)", *each(
            lambda d: f"{1e3 * d['steering_dead_time_s']:.0f} ms, "
                      f"{1e3 * d['steering_t63_s']:.0f} ms "
                      f"({1e3 * d['steering_delay_configured_s']:.0f} ms)")],
    ]


def _section_plant(r: dict) -> list[str]:
    cmd = r["commands"]["identify_mf"].replace("--tyre mf", "--tyre mf|linear|contact")
    return [f"`{cmd}`: the whole car measured on circles, steps, friction limits, a slope",
            "and under full braking; what each test is:",
            "[vehicle.md](vehicle.md#what-the-plant-is-measured).",
            "", *_table(["", "mf (default)", "linear", "contact (plain MuJoCo)"],
                        _identify_rows(r)), ""]


CLOSED_LOOP = (("status", "status", None), ("cross_track_rms_m", "ηxt RMS", (4, "m")),
               ("cross_track_max_m", "ηxt max", (4, "m")),
               ("lateral_error_max_m", "ηe max", (4, "m")),
               ("steer_max_rad", "δf max", (3, "rad")),
               ("steer_rate_rms_rad_s", "δ̇f RMS", (4, "rad/s")),
               ("lateral_accel_max_mps2", "ay max", (2, "m/s²")),
               ("switching_norm_max", "‖φN‖ max", (4, "")),
               ("slip_angle_max_rad", "α max", (4, "rad")))


def _runs(r: dict) -> dict[tuple[str, str], dict]:
    return {(x["scenario"], x["controller"]): x for x in r["runs"]}


def _section_closed_loop(r: dict) -> list[str]:
    runs = _runs(r)
    rows = []
    for name in r["scenarios"]:
        x = runs.get((name, "emrac"))
        if x is None:
            continue
        cells = [f"`{name}`"]
        for key, _, fmt in CLOSED_LOOP:
            if fmt is None:  # the status, and where a failed run ended
                cells.append("finished" if x["status"] == "finished" else _outcome(x))
            else:
                cells.append(_f(x[key], *fmt))
        rows.append(cells)
    peak = max((p for p in r["tyre"] if p["kind"] == "lateral"),
               key=lambda p: -abs(p["fz_n"] - 4000.0))
    return [f"`{r['commands']['compare']}`, the EMRAC rows (ηxt the cross-track error at the",
            "CG along the car's lateral axis, ηe the controller's lateral state, ay max of a",
            "0.1 s moving average, ‖φN‖ the switching action, α max the largest tyre slip",
            f"angle; the tyre's lateral force peaks at {peak['slip']:.3f} rad at "
            f"{peak['fz_n'] / 1e3:g} kN on μ 1):", "",
            *_table(["scenario", *(h for _, h, _ in CLOSED_LOOP)], rows), ""]


def _section_controllers(r: dict) -> list[str]:
    runs = _runs(r)
    rows, holds, lqr_only = [], 0, []
    for name in r["scenarios"]:
        e, q = runs.get((name, "emrac")), runs.get((name, "lqr"))
        cells = [f"`{name}`"] + [_outcome(runs.get((name, c))) for c in CONTROLLERS]
        ratio = "–"
        if e and q and q["status"] == "finished":
            if e["status"] == "finished":
                value = e["cross_track_rms_m"] / q["cross_track_rms_m"]
                ratio = f"{value:.3f}"
                holds += value <= 1.05
            if e["status"] != "finished" or e["cross_track_rms_m"] > 1.05 * q["cross_track_rms_m"]:
                lqr_only.append(name)
        cells.append(ratio)
        rows.append(cells)
    finished_lqr = sum(1 for n in r["scenarios"]
                       if runs.get((n, "lqr"), {}).get("status") == "finished")
    verdict = ("holds on every one" if not lqr_only else
               "does not hold on " + ", ".join(f"`{n}`" for n in lqr_only))
    return [f"`{r['commands']['compare']}` (ηxt RMS, or the status and the distance where",
            "the run ended; `lqr` is EMRAC's own scheduled design without adaptation):", "",
            *_table(["scenario", *CONTROLLERS, "EMRAC / LQR"], rows), "",
            "The target of never doing worse than its own design (EMRAC finishes wherever LQR",
            f"does, with ηxt RMS ≤ 1.05 × LQR's): LQR finishes {finished_lqr} of the",
            f"{len(r['scenarios'])} shipped scenarios, and the target {verdict}.", ""]


def _section_mpc(r: dict) -> list[str]:
    rows = [[f"`{run['scenario']}`", _outcome(run), _f(run["mpc_solve_ms_mean"], 2, "ms"),
             _f(run["mpc_solve_ms_p99"], 2, "ms"), _f(run["mpc_iterations_mean"], 1),
             str(run["mpc_fallbacks"]), _f(run["real_time_factor"], 1) + "×"]
            for run in r["mpc_runs"]]
    return ["The `mpc` rows of the compare above on the Gaydon scenarios (ηxt RMS; the OSQP",
            "solve per 10 ms tick, wall clock, and the real-time factor depend on the machine",
            "and its load, see Speed):",
            "", *_table(["scenario", "ηxt RMS", "solve mean", "solve p99", "iterations",
                         "fallbacks", "× real time"], rows), ""]


def _section_lane_change(r: dict) -> list[str]:
    def cell(row: dict) -> str:
        passed = row["highest_passed_mps"]
        text = "none" if passed is None else f"{passed:.0f} m/s"
        if row["failed_at_mps"] is not None:
            text += f" ({row['first_cone_struck_above']} at {row['failed_at_mps']:.0f})"
        return text

    runs = r["lane_change"]
    base, wet = runs["lane_change"], runs["lane_change_mu05"]
    wet_rows = {row["controller"]: row for row in wet["results"]}
    rows = [[f"`{row['controller']}`", cell(row),
             cell(wet_rows[row["controller"]]) if row["controller"] in wet_rows else "–"]
            for row in base["results"]]
    return [f"`{r['commands']['lane_change']}`, and the same with `--set friction.mu=0.5`:",
            f"the highest entry speed passed without a cone (entry speeds "
            f"{LANE_CHANGE_SPEEDS} m/s, the car {base['vehicle_width_m']:.2f} m wide; in",
            "brackets the first cone struck at the speed above;",
            "[lane-change.md](lane-change.md), the paths:",
            "[the shipped plant](lane-change-3888-2.png),",
            "[μ 0.5](lane-change-3888-2-mu05.png)):", "",
            *_table(["controller", "μ 1", "μ 0.5"], rows), ""]


def _section_thesis(r: dict) -> list[str]:
    rob = r["robustness"]
    cases = {c["scenario"]: c for c in rob["cases"]}
    rows = [[f"`{n}`", _f(cases[n]["cross_track_rms_m"], 4, "m"),
             _f(cases[n]["lateral_error_max_m"], 4, "m"), _f(cases[n]["steer_max_rad"], 4, "rad")]
            for n in ROBUSTNESS_CASES if n in cases]
    # what decides each claim: from the claims' experiments (`report --experiments`);
    # figures measured before that column existed render without it
    decided = all("decides" in c for c in r["claims"])
    claims = [[c["claim"], c["measured"].replace("|", "\\|"), c["verdict"],
               *([c["decides"].replace("|", "\\|")] if decided else [])]
              for c in r["claims"]]
    return [f"`{r['commands']['robustness']}`: the three actuator cases; the largest",
            "steering difference from the nominal run is "
            f"{rob['steer_max_difference_rad']:.5f} rad.", "",
            *_table(["case", "ηxt RMS", "ηe max", "δf max"], rows), "",
            f"`{r['commands']['report']}`, on the folders `robustness` wrote: the claims",
            "of the thesis's §5.4 on `gaydon` (what they mean and what they show:",
            "[emrac.md](emrac.md#what-the-thesis-reports-and-what-the-testbed-measures))" +
            ("; what decides each, from the claims' experiments that `--experiments` runs:"
             if decided else "."),
            *(["[emrac.md](emrac.md#what-decides-each-claim-the-claims-experiments)."]
              if decided else []), "",
            *_table(["claim", "measured", "", *(["what decides it"] if decided else [])],
                    claims), ""]


def _section_rear_axle(r: dict) -> list[str]:
    """EMRAC with the look-ahead point along the rear axle's velocity, against the default
    (the body axis, the compare rows), on every shipped scenario."""
    runs = _runs(r)

    def cell(x: dict) -> str:
        return _f(x["cross_track_rms_m"], 4, "m") if x["status"] == "finished" else \
            _outcome(x)

    rows, better = [], 0
    for x in r["rear_axle"]:
        body = runs.get((x["scenario"], "emrac"))
        if body is None:
            continue
        wins = x["status"] == "finished" and (body["status"] != "finished" or
                                              x["cross_track_rms_m"] < body["cross_track_rms_m"])
        better += wins
        ratio = x["cross_track_rms_m"] / body["cross_track_rms_m"] \
            if "finished" == x["status"] == body["status"] else None
        rows.append([f"`{x['scenario']}`", cell(body), cell(x),
                     "–" if ratio is None else f"{ratio:.3f}"])
    return [f"`{r['commands']['rear_axle']}`: EMRAC's ηxt RMS with the look-ahead point",
            "along the rear axle's velocity, against the default body axis (the compare rows",
            f"above); better on {better} of {len(rows)} shipped scenarios, so the default stays",
            "the body axis ([emrac.md](emrac.md#what-decides-each-claim-the-claims-experiments)):",
            "", *_table(["scenario", "body axis", "rear axle's velocity", "ratio"], rows), ""]


SENSOR_CASES = (("gaydon", "ideal"), ("gaydon-sensors", "automotive"),
                ("gaydon-gnss", "degraded"))


def _section_sensors(r: dict) -> list[str]:
    """Each controller on ideal, automotive and degraded sensors (docs/sensors.md), the
    EKF's errors and consistency, its cost, and the drift of EMRAC's gains without σ."""
    if "bench_sensors" not in r:
        return ["(not measured yet: run `.venv/bin/python docs/results.py`)", ""]
    runs = _runs(r)
    rows = []
    for c in CONTROLLERS:
        cells = [c] + [_outcome(runs.get((name, c))) for name, _ in SENSOR_CASES]
        est = (runs.get(("gaydon-sensors", c)) or {}).get("estimation") or {}
        cells += [_f(est.get("vy_error_rms_mps"), 4, "m/s"),
                  _f(est.get("heading_error_rms_rad"), 5, "rad"),
                  _f(est.get("lateral_error_rms_m"), 4, "m"),
                  _f(est.get("nees_inside_fraction"), 3)]
        rows.append(cells)
    b = r["bench_sensors"]
    tick = b["per_tick_us"]
    from sim.experiment.metrics import noise_share_per_lap

    default = runs.get(("beyond-noise", "emrac")) or {}
    bare = r["drift"][0] if r["drift"] else {}

    def share(noisy: dict, key: str) -> list[float]:  # the noise's part of ΔK, each lap
        clean = (r.get(key) or [{}])[0].get("gain_per_lap") or []
        return noise_share_per_lap(noisy.get("gain_per_lap") or [], clean)

    def laps(values: list[float]) -> str:
        # lap 1 is the warm-up (ΔK starts at 0; 1/σ = 20 s): growth from lap 2
        growth = f" ({values[-1] / values[1]:.2f}× lap 2's in the last)" \
            if len(values) > 2 else ""
        return ", ".join(f"{1e3 * v:.1f}" for v in values) + growth

    return [f"From `{r['commands']['compare']}`: ηxt RMS of each controller on the ideal",
            "sensors (`gaydon`), the automotive ones (`gaydon-sensors`) and the degraded ones",
            "(`gaydon-gnss`), both through the EKF, and the EKF's errors on `gaydon-sensors`",
            "(NEES: the share of ticks inside the 95 % χ² bounds of 7 states):", "",
            *_table(["controller", *(f"ηxt RMS, {label}" for _, label in SENSOR_CASES),
                     "vy error RMS", "heading error RMS", "lateral error RMS",
                     "NEES inside"], rows), "",
            f"`{r['commands']['bench_sensors']}`: ratio to raw stepping {b['ratio']:.2f}; the",
            f"sensors and the filter cost {tick['sensing']:.1f} µs a tick (projection "
            f"{tick['projection']:.1f}, controller {tick['controller']:.1f}, other "
            f"{tick['other']:.1f} µs).", "",
            "`beyond-noise`, the noise's share of EMRAC's adapted state gain in each lap it",
            "completed, ‖ΔK̄ − ΔK̄ideal‖ × 10³ (the lap's mean ΔK against the same controller's",
            f"on ideal sensors, `{r['commands'].get('drift_ideal', 'not measured yet')}` and "
            "the same with σ = 0; see",
            "docs/sensors.md): with the defaults (the compare rows)",
            f"{laps(share(default, 'drift_ideal'))}; without σ-modification and switching",
            f"(`{r['commands']['drift']}`) {laps(share(bare, 'drift_bare_ideal'))}; that run:",
            f"{_outcome(bare or None)}. ‖ΔK‖ at each lap's end, for comparison: defaults",
            f"{', '.join(f'{v:.4f}' for v in default.get('gain_norm_per_lap') or [])}; σ = 0",
            f"{', '.join(f'{v:.4f}' for v in bare.get('gain_norm_per_lap') or [])}.", ""]


def _section_speed(r: dict) -> list[str]:
    b, g, m = r["bench"], r["gym"], r["measured"]
    per_tick = ", ".join(f"{k} {v:.1f}" for k, v in b["per_tick_us"].items())
    rows = [["raw mj_step", f"{b['raw_steps_per_s']:,.0f} steps/s"],
            ["closed loop", f"{b['closed_loop_steps_per_s']:,.0f} steps/s"],
            ["ratio (closed loop / raw)", f"{b['ratio']:.2f}"],
            ["ratio with recording", f"{b['ratio_recording']:.2f}"],
            ["recording overhead", f"{100 * b['recording_overhead']:.1f} %"],
            ["real-time factor", f"{b['real_time_factor']:.0f}×"],
            [f"closed loop on {b['against_tyre']} tyres",
             f"{b['against_closed_loop_steps_per_s']:,.0f} steps/s"],
            [f"{b['tyre']} closed loop against {b['against_tyre']}'s",
             f"{b['closed_loop_speed_ratio_to_against']:.2f}×"],
            ["per tick (µs)", per_tick]]
    gym = [["Gymnasium environment", f"{g['env_ticks_per_s']:,.0f} ticks/s"],
           *([["TrackEnv itself (no wrappers)", f"{g['raw_env_ticks_per_s']:,.0f} ticks/s"],
              ["2-environment sync vector (both counted)",
               f"{g['vector_2_env_ticks_per_s']:,.0f} ticks/s"]]
             if "raw_env_ticks_per_s" in g else []),  # measured since the vector was added
           ["closed loop, its own EMRAC", f"{g['closed_loop_ticks_per_s']:,.0f} ticks/s"],
           ["closed loop, the same heading law as a controller",
            f"{g['closed_loop_same_law_ticks_per_s']:,.0f} ticks/s"],
           ["environment / closed loop (EMRAC)", f"{g['env_ratio_to_closed_loop']:.2f}"],
           ["environment / the same law", f"{g['env_ratio_to_same_law']:.2f}"]]
    load = m.get("load_average_at_start")
    return ["**These depend on the machine and on what else runs on it** (here: "
            f"{m['cpu']}, {m['cores']} cores"
            + (f", load average {load:.2f} when the script started" if load is not None else "")
            + "). The ratios travel better than the rates.", "",
            f"`{r['commands']['bench']}`: a whole Gaydon run after an untimed warm-up; rates",
            "are medians of interleaved repeats, ratios medians of each repeat's own quotients:",
            "", *_table(["", b["tyre"] + " tyres"], rows), "",
            f"`{r['commands']['gym']}`: the environment made by `gymnasium.make`, wrappers",
            "included, steered by a heading law on its observations, against the closed loop:",
            "", *_table(["", ""], gym), ""]


def _section_world(r: dict) -> list[str]:
    w, cmds = r["world"], r["commands"]
    c, aero = w["crosswind"], w["aero"]
    cross = [["relative air speed, wind across", f"{c['speed_mps'] * 3.6:.0f} km/h car, "
              f"{c['wind_speed_mps']:.0f} m/s over {c['zone_length_m']:.0f} m (rise "
              f"{c['rise_m']:.0f} m)"],
             [f"lateral deviation {c['after_s']:.0f} s after the zone",
              _f(c["lateral_deviation_after_m"], 3, "m")],
             [f"yaw rate {c['after_s']:.0f} s after the zone",
              _f(c["yaw_rate_after_radps"], 4, "rad/s")],
             ["peak yaw rate in the zone", _f(c["yaw_rate_peak_radps"], 4, "rad/s")],
             ["peak lateral acceleration", _f(c["lateral_accel_peak_mps2"], 2, "m/s²")],
             ["peak side force, yaw moment", f"{c['side_force_peak_n']:.0f} N, "
              f"{c['yaw_moment_peak_nm']:.0f} N·m"],
             ["centre of pressure ahead of the CG", _f(c["centre_of_pressure_ahead_m"], 2, "m")]]
    rough = [[x["class"], _f(x["wheel_load_rms_ratio"], 3),
              _f(x.get("wheel_load_rms_ratio_max"), 3),
              _f(100 * x["lifted_share"] if x.get("lifted_share") is not None else None, 1,
                 "%")] for x in w["rough_road"]]
    ld, empty = w["loaded"], w["empty"]
    p = ld["payload"]
    loads = [[k, f"{empty['wheel_loads_n'][k]:.0f}", f"{ld['wheel_loads_n'][k]:.0f}"]
             for k in ld["wheel_loads_n"]]
    runs = _runs(r)
    rows = []
    for name in WORLD_SCENARIOS:
        for ctrl in CONTROLLERS:
            x = runs.get((name, ctrl))
            if x is None:
                continue
            status = "finished" if x["status"] == "finished" else _outcome(x)
            rows.append([f"`{name}`", ctrl, status, _f(x["cross_track_rms_m"], 4, "m"),
                         _f(x["cross_track_max_m"], 4, "m")])
    bench = [[f"`{name}`", f"{b['against_closed_loop_steps_per_s']:,.0f}",
              f"{b['closed_loop_steps_per_s']:,.0f}",
              f"{b['closed_loop_speed_ratio_to_against']:.2f}×"]
             for name, b in w["bench"].items()]
    return [f"`{cmds['identify_mf']}`: ISO 12021's open-loop crosswind test (steering held "
            "straight) with the car's aerodynamics (A "
            f"{aero['frontal_area_m2']:g} m², Cy' {aero['side_force_slope_per_rad']:g} /rad, "
            f"CMz' {aero['yaw_moment_slope_per_rad']:g} /rad, CdA {aero['drag_area_m2']:g} "
            "m²; models/README.md):", "", *_table(["", ""], cross), "",
            "The wheel loads' variation straight at 20 m/s on each ISO 8608 class "
            "(σ(Fz)/mean, the four wheels' mean and the largest; the share of physics steps "
            "a wheel was off the road):", "",
            *_table(["class", "σ(Fz)/Fz", "largest", "lifted"], rough), "",
            f"`{cmds['identify_loaded']}`: {p['mass_kg']:.0f} kg at "
            f"{', '.join(f'{v:g}' for v in p['position_m'])} m from the empty car's CG; mass "
            f"from the measured wheel loads {ld['mass_kg']:.0f} kg, lf {ld['lf_m']:.3f} m, "
            f"lr {ld['lr_m']:.3f} m, yaw inertia {ld['yaw_inertia_kgm2']:.0f} kg·m²; "
            "understeer gradient " + ", ".join(f"{k:.2f}" for k in
                                               ld["understeer_gradient_deg_per_g"]) +
            " deg/g (empty " + ", ".join(f"{k:.2f}" for k in
                                        empty["understeer_gradient_deg_per_g"]) +
            f"; single-track at the loads {ld['predicted_understeer_gradient_deg_per_g']:.2f}"
            f", empty {empty['predicted_understeer_gradient_deg_per_g']:.2f}):", "",
            *_table(["wheel", "empty (N)", "loaded (N)"], loads), "",
            f"`{cmds['compare']}`, the disturbance scenarios (status, ηxt RMS and max):", "",
            *_table(["scenario", "controller", "status", "ηxt RMS", "ηxt max"], rows), "",
            "What a disturbance costs the closed loop (`" + cmds[f"bench_{WORLD_BENCH[0]}"] +
            "` and the same for each; interleaved repeats, the ratio is gaydon's speed over "
            "the disturbed run's):", "",
            *_table(["scenario", "its steps/s", "gaydon's steps/s", "cost"], bench), ""]


# The README's table at a glance: the scenarios the issues asked to see side by side there.
GLANCE_SCENARIOS = (("gaydon", "ideal sensors"), ("gaydon-sensors", "automotive sensors"),
                    ("gaydon-gnss", "degraded sensors"), ("gaydon-crosswind", "crosswind"),
                    ("gaydon-rough", "rough road (C)"), ("gaydon-loaded", "loaded car"))
GLANCE_START = "<!-- results at a glance: generated by docs/results.py from docs/results.json -->"
GLANCE_END = "<!-- end of results at a glance -->"


def glance(r: dict) -> list[str]:
    """The README's block: each controller's ηxt RMS on the Gaydon variants, its highest
    ISO 3888-2 entry speed, and the MPC's solve time."""
    runs = _runs(r)
    lanes = {row["controller"]: row for row in r["lane_change"]["lane_change"]["results"]}
    head = ["controller", *(f"`{s}`" for s, _ in GLANCE_SCENARIOS), "ISO 3888-2"]
    rows = []
    for c in CONTROLLERS:
        passed = lanes.get(c, {}).get("highest_passed_mps")
        rows.append([f"`{c}`", *(_glance_cell(runs.get((s, c))) for s, _ in GLANCE_SCENARIOS),
                     "none" if passed is None else f"{passed:.0f} m/s"])
    mpc = next(run for run in r["mpc_runs"] if run["scenario"] == "gaydon")
    what = ", ".join(f"`{s}` {what}" for s, what in GLANCE_SCENARIOS)
    return [GLANCE_START, "", f"Cross-track error ηxt, RMS / max over the whole run (or how "
            f"the run ended), on the Gaydon track with {what}; and the highest entry speed "
            "through the ISO 3888-2 lane change without a cone:", "",
            *_table(head, rows), "",
            f"The MPC's OSQP solve on `gaydon`: {_f(mpc['mpc_solve_ms_mean'], 2, 'ms')} a tick "
            f"on average, {_f(mpc['mpc_solve_ms_p99'], 2, 'ms')} at the 99th percentile, "
            f"{_f(mpc['real_time_factor'], 1)}× real time (wall clock: "
            "[`results.md`](docs/results.md#speed) says on what machine).", "",
            *_glance_claims(r), GLANCE_END]


def _glance_claims(r: dict) -> list[str]:
    """The thesis's claims on `gaydon`: each verdict and, in short, what decides it (the
    decides cell's lead phrase, before its figures; results.md has them)."""
    if not all(c.get("decides") for c in r["claims"]):
        return []
    rows = [[c["claim"], c["verdict"], c["decides"].split(":")[0]] for c in r["claims"]]
    return ["The thesis's §5.4 claims on `gaydon`, and what decides each (the figures, from "
            "the runs `emrac-sim report --experiments` makes: "
            "[`results.md`](docs/results.md#the-thesiss-experiment-54)):", "",
            *_table(["claim", "on `gaydon`", "what decides it"], rows), ""]


def _glance_cell(run: dict | None) -> str:
    if run is None or run["status"] != "finished":
        return _outcome(run)
    return f"{run['cross_track_rms_m']:.4f} / {run['cross_track_max_m']:.3f} m"


def readme_with_glance(readme: str, r: dict) -> str:
    """The README with its generated block replaced by the figures of ``r``."""
    start, end = readme.index(GLANCE_START), readme.index(GLANCE_END) + len(GLANCE_END)
    return readme[:start] + "\n".join(glance(r)) + readme[end:]


def render(r: dict) -> str:
    m = r["measured"]
    commit = m["commit"] + (" with uncommitted changes" if m["uncommitted_changes"] else "")
    lines = ["# Measured figures", "",
             "<!-- generated by `.venv/bin/python docs/results.py` from docs/results.json: "
             "do not edit -->", "",
             "Every figure on this page was measured by the command shown beside it (2 ms",
             "physics, 10 ms control), and `.venv/bin/python docs/results.py` re-measures",
             "them all and rewrites the page. Everything but the speed figures is",
             "reproducible to the last digit: the same scenario gives the same `trace_sha256`.",
             "What the figures mean: [vehicle.md](vehicle.md) (the tyre and the plant),",
             "[emrac.md](emrac.md) (the runs, the controllers, the thesis's claims) and",
             "[design.md](design.md#speed) (speed).", "",
             f"Measured on {m['date']}, commit {commit}, {m['cpu']}, {m['cores']} cores; the",
             f"script took {m['wall_s'] / 60:.1f} min.", "",
             "## Tracks", "", *_section_tracks(r), *_section_opendrive(r),
             "## The tyre", "", *_section_tyre(r),
             "## The plant", "", *_section_plant(r),
             "## Closed loop: every shipped scenario", "", *_section_closed_loop(r),
             "## The controllers side by side", "", *_section_controllers(r),
             *(["## The MPC baseline on the Gaydon scenarios", "", *_section_mpc(r)]
               if "mpc_runs" in r else []),
             *(["## The ISO 3888-2 lane change", "", *_section_lane_change(r)]
               if "lane_change" in r else []),
             "## The thesis's experiment (§5.4)", "", *_section_thesis(r),
             *(["### The look-ahead point along the rear axle's velocity", "",
                *_section_rear_axle(r)] if "rear_axle" in r else []),
             *(["## The world pushes back: wind, rough roads, a loaded car", "",
                *_section_world(r)] if "world" in r else []),
             "## Sensors and the estimator", "", *_section_sensors(r),
             "## Speed", "", *_section_speed(r)]
    return "\n".join(lines).rstrip("\n") + "\n"


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def main(argv: list[str]) -> int:
    if argv == ["--render"]:
        figures = json.loads(JSON_PATH.read_text(encoding="utf-8"))
    elif not argv:
        figures = measure()
        _write(JSON_PATH, json.dumps(figures, indent=1, ensure_ascii=False) + "\n")
    else:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    text = render(figures)
    _write(MD_PATH, text)
    _write(README_PATH, readme_with_glance(README_PATH.read_text(encoding="utf-8"), figures))
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
