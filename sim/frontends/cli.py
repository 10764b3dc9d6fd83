"""The command line: ``emrac-sim run | robustness | compare | lane-change | report | sweep |
map | track | identify | tyre | bench``.

User errors (``InputError``) are caught here once: one line on stderr, exit code 2, no
traceback (``--debug`` shows one). Exit codes: 0 finished, 1 a run that ended early (its
outputs are still written), 2 bad input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import warnings
from pathlib import Path

from sim.experiment.output import Interrupted, OutputError
from tracks import GRAVITY, InputError, InputWarning

from .exits import EXIT_EARLY, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_OK

TYRE_MODES = ("mf", "linear", "contact")  # sim.physics.tyres.TYRE_MODES, without importing MuJoCo

class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, like every other input error
        raise InputError("command line", message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="emrac-sim", description="EMRAC lateral-control testbed on a MuJoCo car.")
    p.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)

    def run_options(q: argparse.ArgumentParser, rrd_default: str = "") -> None:
        q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scenario value, e.g. --set steering.delay=0.08")
        q.add_argument("--rrd", type=Path, metavar="PATH",
                       help="write the Rerun recording to PATH" +
                            (f" ({rrd_default}; --rrd or --metrics replaces that folder)"
                             if rrd_default else " (default: none)"))
        q.add_argument("--live", action="store_true", help="stream to a running viewer")
        q.add_argument("--quiet", action="store_true", help="print nothing but errors")

    r = sub.add_parser("run", help="drive one scenario and report its metrics")
    r.add_argument("scenario", nargs="?", default="gaydon", help="name or FILE.toml")
    r.add_argument("--track", help="gaydon, a shipped circuit or road name, FILE.csv, "
                   "FILE.xodr or FILE.xodr#ID,ID,… (a route of OpenDRIVE roads)")
    r.add_argument("--controller", metavar="SPEC",
                   help="emrac, lqr, pure-pursuit, stanley, mpc, package.module:Class or "
                        "path/to/file.py:Class (default: the scenario's)")
    r.add_argument("--trace", type=Path, metavar="PATH",
                   help="write the trace (every column) to PATH, .parquet or .csv, instead "
                        "of the run folder's trace.parquet")
    r.add_argument("--metrics", type=Path, metavar="PATH",
                   help="write the metrics JSON to PATH; with --metrics or --rrd no run "
                        "folder is made and only the files named are written")
    r.add_argument("--no-record", action="store_true",
                   help="write no recording (run.rrd); the run folder still gets "
                        "metrics.json and trace.parquet")
    r.add_argument("--no-trace", action="store_true",
                   help="write no trace.parquet into the run folder")
    run_options(r, "by default every run writes runs/<scenario>[-<track>][-<controller>]"
                   "[-<hash>]/ with metrics.json, trace.parquet and run.rrd")

    rb = sub.add_parser("robustness", help="the thesis's three actuator cases side by side")
    rb.add_argument("--json", action="store_true")
    rb.add_argument("--split", action="store_true",
                    help="with --rrd DIR/NAME.rrd: one file per case instead of one file")
    run_options(rb)

    c = sub.add_parser("compare", help="every controller on every scenario, in parallel")
    c.add_argument("--scenarios", default="gaydon,gaydon-slow-actuator,gaydon-wet")
    c.add_argument("--controllers", default="emrac,lqr,pure-pursuit,stanley",
                   help="comma-separated: names, package.module:Class or file.py:Class")
    c.add_argument("--json", action="store_true")
    c.add_argument("--jobs", type=int, default=0, help="processes (0: one per core)")
    run_options(c)

    lc = sub.add_parser("lane-change", help="the highest entry speed through the ISO 3888 "
                        "lane change without a cone, per controller")
    lc.add_argument("scenario", nargs="?", default="gaydon",
                    help="the car and controller settings (name or FILE.toml)")
    lc.add_argument("--standard", choices=("3888-1", "3888-2"), default="3888-2")
    lc.add_argument("--controllers", default="emrac,lqr,mpc,pure-pursuit,stanley",
                    help="comma-separated: names, package.module:Class or file.py:Class")
    lc.add_argument("--speeds", default="10:30:1", metavar="START:STOP:STEP",
                    help="entry speeds tried in turn, m/s (STOP included)")
    lc.add_argument("--figure", type=Path, metavar="PATH",
                    help="the paths' figure (default: runs/lane-change-STANDARD.png)")
    lc.add_argument("--json", action="store_true")
    lc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario value, e.g. --set friction.mu=0.5")

    rp = sub.add_parser("report", help="the thesis's figures and claims from saved runs")
    rp.add_argument("folders", nargs="*", type=Path, metavar="RUN_FOLDER",
                    help="run folders (metrics.json + trace.parquet); the first is the "
                         "run the single-run figures show")
    rp.add_argument("--scenario", action="append", default=[], metavar="NAME",
                    help="the run folder runs/NAME (repeatable)")
    rp.add_argument("--out", type=Path, help="where to write (default runs/reports/<first run>)")
    rp.add_argument("--experiments", action="store_true",
                    help="first run the claims' experiments into runs/claims/ (9 runs of "
                         "gaydon, each changing one thing; about 2–3 min): the table's "
                         "'what decides it' is read from them")

    sw = sub.add_parser("sweep", help="many runs over a grid or a sample, into one table")
    sw.add_argument("spec", type=Path, help="the sweep's SPEC.toml (see sim/sweeps/)")
    sw.add_argument("--backend", choices=("local", "ray"), default="local")
    sw.add_argument("--address", help="a Ray cluster's address (default: a local Ray)")
    sw.add_argument("--jobs", type=int, help="local processes (default: one per core)")
    sw.add_argument("--out", type=Path, help="output folder (default runs/sweeps/<spec name>)")
    sw.add_argument("--resume", action="store_true",
                    help="skip the cases already in the table")
    sw.add_argument("--keep-traces", action="store_true",
                    help="write each case's trace to OUT/traces/")
    sw.add_argument("--rrd-cases", metavar="FILTER",
                    help="record these cases to OUT/recordings/: all, failed, or KEY=VALUE")
    sw.add_argument("--plot", action="store_true", help="draw the maps of a two-axis sweep")
    sw.add_argument("--bench", action="store_true",
                    help="time the cases one after another, then as a sweep; write no table")
    sw.add_argument("--json", action="store_true")
    sw.add_argument("--quiet", action="store_true")

    mp = sub.add_parser("map", help="envelope maps of a sweep's table")
    mp.add_argument("table", type=Path, help="a sweep's results.parquet")
    mp.add_argument("--x", required=True, help="the swept key along x")
    mp.add_argument("--y", required=True, help="the swept key along y")
    mp.add_argument("--metric", default="cross_track_rms_m")
    mp.add_argument("--controllers", help="comma-separated (default: all in the table)")
    mp.add_argument("--png", type=Path, help="the figure (default beside the table)")

    sc = sub.add_parser("scenario", help="a scenario resolved: what it changes from the "
                        "defaults, or (--show) the complete file")
    sc.add_argument("scenario", nargs="?", help="name or FILE.toml (default: gaydon)")
    sc.add_argument("--show", action="store_true",
                    help="print the complete resolved file, every key with its range")
    sc.add_argument("--keys", action="store_true",
                    help="print the reference of every key (Markdown)")
    sc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a scenario value first")

    t = sub.add_parser("track", help="print a track's figures")
    t.add_argument("track", nargs="?", default="gaydon")
    t.add_argument("--json", action="store_true")
    t.add_argument("--roads", action="store_true",
                   help="list an OpenDRIVE file's roads outside junctions, with their "
                        "lengths and links, to pick a route (FILE.xodr#ID,ID,…) from")

    i = sub.add_parser("identify", help="measure the whole car: circles, steps, grip, brakes")
    i.add_argument("--tyre", choices=TYRE_MODES, default="mf", help="tyre model (default mf)")
    i.add_argument("--tir", type=Path, help="tyre property file (default the shipped one)")
    i.add_argument("--scenario", help="also measure this scenario's loaded car ([load]: "
                   "e.g. gaydon-loaded)")
    i.add_argument("--json", action="store_true")

    ty = sub.add_parser("tyre", help="the compiled tyre's steady-state curves on a rig")
    ty.add_argument("--fz", type=float, nargs="+", default=[2000.0, 4000.0, 6000.0],
                    metavar="N", help="wheel loads (N), default 2000 4000 6000")
    ty.add_argument("--mu", type=float, default=1.0, help="road friction (default 1)")
    ty.add_argument("--model", choices=("mf", "linear"), default="mf")
    ty.add_argument("--tir", type=Path, help="tyre property file (default the shipped one)")
    ty.add_argument("--png", type=Path, help="draw the curves into this PNG file")
    ty.add_argument("--json", action="store_true")

    b = sub.add_parser("bench", help="closed-loop speed against raw mj_step, one process")
    b.add_argument("--scenario", default="gaydon", help="name or FILE.toml (default gaydon)")
    b.add_argument("--ticks", type=int, default=5000,
                   help="control ticks per run (default 5000; 24275 is a whole Gaydon run)")
    b.add_argument("--repeats", type=int, default=3,
                   help="interleaved repeats, medians reported (default 3; noisy machines "
                        "want more)")
    b.add_argument("--tyre", choices=TYRE_MODES, help="the plant's tyres (default: the "
                   "scenario's)")
    b.add_argument("--against", choices=TYRE_MODES,
                   help="also time the closed loop with these tyres, in the same run")
    b.add_argument("--against-scenario", metavar="NAME",
                   help="also time this scenario's closed loop in the same repeats (e.g. "
                        "gaydon against gaydon-rough: what a disturbance costs)")
    b.add_argument("--gym", action="store_true",
                   help="time the Gymnasium environment against the closed loop instead")
    b.add_argument("--json", action="store_true", help="print the figures as JSON")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    debug = "--debug" in argv
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default", InputWarning)
            warnings.showwarning = _show_warning
            return _dispatch(_parser().parse_args(argv))
    except InputError as err:
        if debug:
            raise
        print(f"emrac-sim: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except Interrupted as stage:
        print(f"emrac-sim: {stage}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:  # before a run's loop took Ctrl-C over
        print("emrac-sim: interrupted before the run started", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OutputError as err:
        if debug:
            raise
        print(f"emrac-sim: error: {err}", file=sys.stderr)
        return EXIT_EARLY
    except BrokenPipeError:
        # The reader went away (`emrac-sim compare --json | head`): stop quietly, and keep
        # Python from complaining about the unflushed stdout at exit.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_EARLY


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"emrac-sim: warning: {message}", file=sys.stderr)


# Commands that simulate live in their own modules, imported only when run, so that
# `track` and errors stay quick.
_COMMANDS = {"run": ("frontends.commands", "cmd_run"),
             "robustness": ("frontends.commands", "cmd_robustness"),
             "report": ("frontends.commands", "cmd_report"),
             "sweep": ("frontends.sweep_command", "cmd_sweep"),
             "map": ("frontends.sweep_command", "cmd_map"),
             "compare": ("frontends.compare", "cmd_compare"),
             "lane-change": ("frontends.lane_change_command", "cmd_lane_change"),
             "bench": ("frontends.bench_command", "cmd_bench"),
             "scenario": ("frontends.scenario_command", "cmd_scenario")}


def _dispatch(args) -> int:
    if args.command is None:
        _parser().print_help()
        return EXIT_OK
    if args.command == "track":
        return _cmd_track(args)
    if args.command == "identify":
        return _cmd_identify(args)
    if args.command == "tyre":
        return _cmd_tyre(args)
    module, function = _COMMANDS[args.command]
    return getattr(importlib.import_module(f"sim.{module}"), function)(args)


def track_figures(spec: str) -> dict:
    """A track's figures, measured on the path as imported. A path the car cannot drive
    (curvature beyond the steering limit, a bank beyond the grip) still gets its figures,
    with ``drivable`` false and ``problem`` the one line saying where."""
    import numpy as np

    import tracks
    from emrac import VehicleParams

    max_curvature = VehicleParams().max_curvature
    track = tracks.load_track(spec)
    problem = None
    try:
        tracks.load_track(spec, max_curvature=max_curvature)
        profile = tracks.speed_profile(track)
    except InputError as err:
        problem, profile = str(err), None
    x0, x1, y0, y1 = track.bounds
    kappa = track.curvature
    figures = {
        "name": track.name,
        "length_m": track.length,
        "closed": bool(track.closed),
        "x_min": x0, "x_max": x1, "y_min": y0, "y_max": y1,
        "curvature_min": float(kappa.min()),
        "curvature_max": float(kappa.max()),
        "min_radius_m": float(1.0 / max(np.abs(kappa).max(), 1e-12)),
        "drivable": problem is None,
        "problem": problem,
        "speed_min_mps": None, "speed_max_mps": None, "duration_s": None,
        "lateral_accel_max_mps2": None,
    }
    if profile is not None:
        # what the tyres supply across the road: v²κ·cos β − g·sin β into the turn
        into = tracks.speed.bank_into_turn(track)
        lateral = profile.speed**2 * np.abs(kappa) * np.cos(into) - GRAVITY * np.sin(into) \
            if track.bank is not None and np.any(track.bank != 0) \
            else profile.speed**2 * np.abs(kappa)
        figures.update({
            "speed_min_mps": float(profile.speed.min()),
            "speed_max_mps": float(profile.speed.max()),
            "duration_s": profile.duration,
            "lateral_accel_max_mps2": float(np.max(np.abs(lateral))),
        })
    # JSON has no infinity or NaN: a figure that is not finite is left out (null)
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
            for k, v in figures.items()}


def _cmd_track(args) -> int:
    if args.roads:
        return _cmd_roads(args)
    figures = track_figures(args.track)
    if args.json:
        print(json.dumps(figures, indent=2, allow_nan=False))
        return EXIT_OK if figures["drivable"] else EXIT_INPUT
    print(f"{figures['name']}: {figures['length_m']:.1f} m, "
          f"{'closed loop' if figures['closed'] else 'open'}")
    print(f"  x {figures['x_min']:.0f} … {figures['x_max']:.0f} m, "
          f"y {figures['y_min']:.0f} … {figures['y_max']:.0f} m")
    print(f"  curvature {figures['curvature_min']:+.4f} … {figures['curvature_max']:+.4f} 1/m"
          f" (min radius {figures['min_radius_m']:.1f} m)")
    if not figures["drivable"]:
        print(f"emrac-sim: error: {figures['problem']}", file=sys.stderr)
        return EXIT_INPUT
    print(f"  speed {figures['speed_min_mps']:.1f} … {figures['speed_max_mps']:.1f} m/s, "
          f"{figures['duration_s']:.1f} s, lateral accel ≤ "
          f"{figures['lateral_accel_max_mps2']:.2f} m/s²")
    return EXIT_OK


def _cmd_roads(args) -> int:
    """The roads outside an OpenDRIVE file's junctions, to pick a route from."""
    import tracks
    from tracks.opendrive import describe_roads

    spec = tracks.shipped_opendrive(args.track) or args.track
    if not tracks.is_opendrive(spec):
        raise InputError("--roads", f"{args.track!r} is not an OpenDRIVE file (FILE.xodr)")
    roads = describe_roads(Path(spec.partition("#")[0]))
    if args.json:
        print(json.dumps(roads, indent=2, allow_nan=False))
        return EXIT_OK
    print(f"{'road':>6} {'length':>9}  start ← … → end")
    for r in roads:
        if r["problem"]:
            print(f"{r['id']:>6} {'':>9}  not importable: {r['problem']}")
            continue
        print(f"{r['id']:>6} {r['length_m']:7.1f} m  {r['start'] or '(open)'}  ·  "
              f"{r['end'] or '(open)'}")
    return EXIT_OK


def _check_tir(path: Path | None) -> None:
    if path is not None:
        from sim.physics.tyres import TyreParameters

        TyreParameters.load(path)  # bad files: one line, before anything runs


def _cmd_identify(args) -> int:
    _check_tir(args.tir)
    from sim.studies.identify import identify

    load = None
    if args.scenario:
        from sim.experiment.scenario import load_scenario

        load = load_scenario(args.scenario).settings.load
    try:
        r = identify(args.tyre, params_file=args.tir, load=load)
    except KeyboardInterrupt:  # its measurements are printed together, at the end
        raise Interrupted("interrupted while measuring the car; nothing was measured "
                          "to the end, so nothing is printed") from None
    if args.json:
        print(json.dumps(r, indent=2))
        return EXIT_OK
    print(f"tyres: {r['tyre_model']}" + (f" ({r['params_file']})" if r["params_file"] else ""))
    for v, cf, cr, k in zip(r["speeds_mps"], r["cornering_stiffness_front_n_per_rad"],
                            r["cornering_stiffness_rear_n_per_rad"],
                            r["understeer_gradient_deg_per_g"], strict=True):
        print(f"  {v:4.0f} m/s: Cf {cf / 1e3:7.1f} kN/rad, Cr {cr / 1e3:7.1f} kN/rad, "
              f"understeer {k:5.2f} deg/g")
    if r["target_cornering_stiffness_front_n_per_rad"] is not None:
        print(f"  tyre file at the static loads: Cf "
              f"{r['target_cornering_stiffness_front_n_per_rad'] / 1e3:.1f}, Cr "
              f"{r['target_cornering_stiffness_rear_n_per_rad'] / 1e3:.1f} kN/rad, understeer "
              f"{r['predicted_understeer_gradient_deg_per_g']:.2f} deg/g (single-track)")
    print(f"  side-slip gradient {r['sideslip_gradient_deg_per_g']:.2f} deg/g; linear up to "
          f"ay {r['linear_range_lateral_accel_mps2']:.1f} m/s² (front axle stiffness within "
          "10 % of its low-ay value)")
    for item in r["friction_limit"]:
        held = item["lateral_accel_fall_off_mps2"]
        used = item["lateral_grip_used"]
        print(f"  μ {item['mu']:.1f}: peak lateral accel {item['lateral_accel_max_mps2']:.2f} "
              f"m/s² (μ·g = {item['mu'] * GRAVITY:.2f})" +
              ("" if used is None else f", the axles using {100 * used['front']:.0f} / "
               f"{100 * used['rear']:.0f} % of their tyres' grip there") +
              ", held past the peak " + ("none: it spins" if held is None else f"{held:.2f} m/s²"))
    loads = r["wheel_loads_n"]
    print("  static wheel loads " + ", ".join(f"{k} {v:.0f}" for k, v in loads.items()) +
          f" N (sum {sum(loads.values()):.0f} N)")
    if r["load_transfer_front"] is not None:
        print(f"  front load transfer at ay 4 m/s²: {r['load_transfer_front']:.3f} "
              f"(estimate {r['load_transfer_front_estimate']:.3f})")
    print(f"  step steer at 20 m/s: yaw-rate response {r['yaw_rate_response_time_s']:.3f} s, "
          f"overshoot {100 * r['yaw_rate_overshoot']:.1f} %" +
          ("" if r["linear_model_yaw_rate_error"] is None else
           f", against the linear single-track model {100 * r['linear_model_yaw_rate_error']:.1f}"
           " % RMS"))
    b = r["braking_stop"]
    print(f"  parked on a 10 % cross-slope: drift {r['parked_drift_m'] * 1e3:.2f} mm in 10 s; "
          f"full brake from 20 m/s: {'stopped' if b['stopped'] else 'NOT stopped'}, "
          f"{'a wheel turned backwards' if b['reverse_spin'] else 'no wheel turned backwards'}"
          f", lowest wheel load {b['min_wheel_load_n']:.0f} N")
    print(f"  steering: delay {r['steering_delay_configured_s'] * 1e3:.0f} ms configured, "
          f"dead time {r['steering_dead_time_s'] * 1e3:.0f} ms, 63 % at "
          f"{r['steering_t63_s'] * 1e3:.0f} ms")
    _print_world(r)
    print(f"  MuJoCo warnings {r['mujoco_warnings']}")
    return EXIT_OK


def _print_world(r: dict) -> None:
    """identify's disturbance figures: the crosswind test, rough roads, the loaded car."""
    c, aero = r["crosswind"], r["aero_parameters"]
    print(f"  crosswind (ISO 12021 open loop, steering held): {c['speed_mps'] * 3.6:.0f} km/h "
          f"through a {c['zone_length_m']:.0f} m zone of {c['wind_speed_mps']:.0f} m/s "
          f"across (rise {c['rise_m']:.0f} m): {c['after_s']:.0f} s after it, lateral "
          f"deviation {c['lateral_deviation_after_m']:.2f} m, yaw rate "
          f"{c['yaw_rate_after_radps']:.4f} rad/s; peaks: yaw rate "
          f"{c['yaw_rate_peak_radps']:.3f} rad/s, ay {c['lateral_accel_peak_mps2']:.2f} m/s², "
          f"side force {c['side_force_peak_n']:.0f} N, yaw moment {c['yaw_moment_peak_nm']:.0f}"
          " N·m")
    print(f"    aerodynamics: A {aero['frontal_area_m2']:g} m², Cy' "
          f"{aero['side_force_slope_per_rad']:g} /rad, CMz' "
          f"{aero['yaw_moment_slope_per_rad']:g} /rad, CdA {aero['drag_area_m2']:g} m², "
          f"centre of pressure {c['centre_of_pressure_ahead_m']:.2f} m ahead of the CG "
          f"({aero['source']})")
    if r["rough_road"]:
        print("  wheel-load variation at 20 m/s (σ(Fz)/mean, four wheels' mean): " +
              ", ".join(f"{x['class']} {x['wheel_load_rms_ratio']:.3f}"
                        if x["wheel_load_rms_ratio"] is not None else f"{x['class']} failed"
                        for x in r["rough_road"]))
    loaded = r["loaded"]
    if loaded:
        p = loaded["payload"]
        loads = loaded["wheel_loads_n"]
        print(f"  loaded car ({p['mass_kg']:.0f} kg at "
              f"{', '.join(f'{v:g}' for v in p['position_m'])} m): mass "
              f"{loaded['mass_kg']:.0f} kg from the wheel loads (model "
              f"{loaded['model_mass_kg']:.0f}), lf {loaded['lf_m']:.3f} m, lr "
              f"{loaded['lr_m']:.3f} m, yaw inertia {loaded['yaw_inertia_kgm2']:.0f} kg·m²")
        print("    static wheel loads " + ", ".join(f"{k} {v:.0f}" for k, v in loads.items()) +
              " N; understeer " + ", ".join(f"{k:.2f}" for k in
                                            loaded["understeer_gradient_deg_per_g"]) +
              f" deg/g (single-track at these loads "
              f"{loaded['predicted_understeer_gradient_deg_per_g']:.2f})")


def _cmd_tyre(args) -> int:
    for fz in args.fz:
        if not (0 < fz <= 50e3):
            raise InputError("--fz", f"expected loads in (0, 50000] N, found {fz:g}")
    if not (0 < args.mu <= 2):
        raise InputError("--mu", f"expected a number in (0, 2], found {args.mu:g}")
    if args.png is not None:
        from sim.experiment.output import check_writable

        check_writable(args.png, "--png")
    from sim.physics.tyres import TyreParameters
    from sim.studies.rig import plot_curves, tyre_curves

    result = tyre_curves(TyreParameters.load(args.tir), args.fz, args.mu, args.model)
    if args.png is not None:
        from sim.experiment.output import atomic_write

        atomic_write(args.png, lambda tmp: plot_curves(result, tmp))
    if args.json:
        print(json.dumps(result))
        return EXIT_OK
    print(f"{result['model']} tyre on the rig ({result['params_file']}), μ {args.mu:g}")
    for c in result["curves"]:
        force = c["fy_n"] if c["kind"] != "longitudinal" else c["fx_n"]
        k = max(range(len(force)), key=lambda i: abs(force[i]))
        unit = "" if c["kind"] == "longitudinal" else " rad"
        print(f"  {c['kind']:12s} Fz {c['fz_n']:6.0f} N: peak |F| {abs(force[k]):7.0f} N at "
              f"slip {c['slip'][k]:+.3f}{unit}")
    if args.png is not None:
        print(f"figure: {args.png}")
    return EXIT_OK

