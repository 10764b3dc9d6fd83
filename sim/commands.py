"""``run`` and ``robustness``: closed-loop runs with their outputs written safely."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from tracks import InputError

from .cli import ROBUSTNESS_CASES, Interrupted, OutputError, exit_code, exit_code_of
from .metrics import compute_metrics
from .output import atomic_write, check_writable, write_json
from .progress import progress_wanted
from .runner import Experiment, RunResult, run
from .scenario import load_scenario


def run_view(result: RunResult, name: str | None = None):
    from viz import RunView

    exp = result.experiment
    g = exp.plant.car.geometry
    return RunView(name or exp.scenario.name, exp.track, result.trace.columns(),
                   g.wheelbase, g.track_width, g.lf, g.lr, g.wheel_radius, g.wheel_centre_z)


def write_recording(path: Path | None, results: list[tuple[str, RunResult]],
                    live: bool = False) -> None:
    """One recording of these runs, written complete to a temporary file and renamed."""
    from viz import record_runs

    views = [run_view(r, name) for name, r in results]
    if path is None:
        record_runs(views, None, live=live)
        return
    atomic_write(path, lambda tmp: record_runs(views, tmp, live=live))


def check_live(args) -> None:
    """``--live`` needs a running viewer: refuse before the run rather than wait after it."""
    if getattr(args, "live", False):
        from viz import viewer_listening
        from viz.recorder import VIEWER_HOST, VIEWER_PORT

        if not viewer_listening():
            raise InputError("--live", f"no Rerun viewer is listening on {VIEWER_HOST}:"
                             f"{VIEWER_PORT}; start one with `rerun`, or use --rrd")


def cmd_run(args) -> int:
    sc = load_scenario(args.scenario, args.set)
    check_live(args)
    no_flags = args.rrd is None and args.metrics is None and not args.no_record
    rrd, metrics_path = args.rrd, args.metrics
    out_dir = None
    if no_flags:
        out_dir = Path("runs") / sc.name
        rrd, metrics_path = out_dir / "run.rrd", out_dir / "metrics.json"
    if args.no_record:
        rrd = None
    for path, option in ((rrd, "--rrd"), (metrics_path, "--metrics")):
        if path is not None and (out_dir is None or path.parent != out_dir):
            check_writable(path, option)
    exp = Experiment.build(sc, track_override=args.track)
    if out_dir is not None:
        make_folder(out_dir)
    result = run(exp, progress=progress_wanted(args.quiet),
                 on_start=None if args.quiet else lambda: _announce(exp))
    metrics = compute_metrics(result)
    write_outputs(metrics_path, metrics, rrd, [(sc.name, result)], live=args.live)
    if not args.quiet:
        print_summary([metrics])
        for message in result.messages:
            print(f"  MuJoCo: {message}")
        if metrics_path is not None:
            print(f"metrics:   {metrics_path}")
        if rrd is not None:
            print(f"recording: {rrd}   (open it with: rerun {rrd})")
    return exit_code(result.status)


def make_folder(folder: Path) -> None:
    """The default output folder, created before the run (a read-only working folder is
    refused then, with nothing simulated)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("runs", f"cannot create the output folder {folder} "
                         f"({exc.strerror or exc.__class__.__name__}); run from a writable "
                         "folder or give --rrd and --metrics") from None
    check_writable(folder / "metrics.json", "runs")


def write_outputs(metrics_path: Path | None, metrics: dict | list, rrd: Path | None,
                  results: list[tuple[str, RunResult]], live: bool = False) -> None:
    """Metrics first (they are small and already computed), then the recording; a file
    that cannot be written is an ``OutputError`` that says what was kept, a Ctrl-C while
    writing an ``Interrupted`` that does; each file is complete or absent."""
    kept: list[str] = []
    try:
        if metrics_path is not None:
            try:
                write_json(metrics_path, metrics)
            except OSError as exc:
                raise OutputError(f"cannot write the metrics {metrics_path} ("
                                  f"{exc.strerror or exc}); nothing was written") from None
            kept.append(str(metrics_path))
        if rrd is not None or live:
            try:
                write_recording(rrd, results, live=live)
            except (OSError, RuntimeError) as exc:
                reason = getattr(exc, "strerror", None) or " ".join(str(exc).split())[:120]
                keep = f"; kept {', '.join(kept)}" if kept else ""
                raise OutputError(f"cannot write the recording {rrd} ({reason}){keep}") \
                    from None
    except KeyboardInterrupt:
        keep = f"kept {', '.join(kept)}" if kept else "nothing was written"
        raise Interrupted(f"interrupted while writing the outputs; {keep}") from None


def _announce(exp: Experiment) -> None:
    laps = f"{exp.laps} laps of " if exp.laps > 1 else ""
    print(f"emrac-sim: running {exp.scenario.name}: {laps}{exp.track.name} "
          f"({exp.track.length:.0f} m), {exp.settings.scene.tyres.mode} tyres; Ctrl-C ends the "
          "run and keeps its outputs", file=sys.stderr, flush=True)


COLUMNS = (("scenario", "scenario", "{}"), ("controller", "controller", "{}"),
           ("status", "status", "{}"), ("cross_track_rms_m", "ηxt rms m", "{:.4f}"),
           ("cross_track_max_m", "ηxt max m", "{:.4f}"), ("lateral_error_max_m", "ηe max m",
                                                         "{:.4f}"),
           ("steer_max_rad", "δf max rad", "{:.4f}"),
           ("steer_rate_rms_rad_s", "δ̇f rms rad/s", "{:.4f}"),
           ("lateral_accel_max_mps2", "ay max m/s²", "{:.2f}"),
           ("switching_norm_max", "‖φN‖ max", "{:.4f}"),
           ("slip_angle_max_rad", "α max rad", "{:.4f}"),
           ("real_time_factor", "× real time", "{:.0f}"))


def print_summary(rows: list[dict], columns=COLUMNS) -> None:
    cells = [[label for _, label, _ in columns]]
    for row in rows:
        cells.append(["–" if row[key] is None else fmt.format(row[key])
                      for key, _, fmt in columns])
    widths = [max(len(r[i]) for r in cells) for i in range(len(columns))]
    for n, r in enumerate(cells):
        print("  ".join(c.rjust(w) if n and i > 2 else c.ljust(w)
                        for i, (c, w) in enumerate(zip(r, widths, strict=True))))


def steer_max_difference(nominal: RunResult, others: list[RunResult]) -> float:
    ref = nominal.trace["steer_applied"]
    worst = 0.0
    for other in others:
        o = other.trace["steer_applied"]
        n = min(len(ref), len(o))
        if n:
            worst = max(worst, float(np.max(np.abs(ref[:n] - o[:n]))))
    return worst


def cmd_robustness(args) -> int:
    scenarios = [load_scenario(name, args.set) for name in ROBUSTNESS_CASES]
    check_live(args)
    if args.split and args.rrd is None:
        raise InputError("--split", "needs --rrd DIR/NAME.rrd (the files are named after it)")
    if args.rrd is not None:
        if args.split:
            for name in ROBUSTNESS_CASES:
                check_writable(args.rrd.with_name(f"{args.rrd.stem}-{name}.rrd"), "--rrd")
        else:
            check_writable(args.rrd, "--rrd")
    experiments = [Experiment.build(sc) for sc in scenarios]
    results = []
    for exp in experiments:
        results.append(run(exp, progress=progress_wanted(args.quiet)))
        if results[-1].status == "interrupted":
            break
    rows = [compute_metrics(r) for r in results]
    # The steering comparison counts only runs that finished, against a finished nominal.
    finished = {r.experiment.scenario.name: r for r in results if r.status == "finished"}
    nominal = finished.get("gaydon")
    others = [r for name, r in finished.items() if name != "gaydon"]
    diff = steer_max_difference(nominal, others) if nominal and others else None
    if args.rrd is not None or args.live:
        named = [(r.experiment.scenario.name, r) for r in results]
        if args.split:
            for name, r in named:
                write_outputs(None, [], args.rrd.with_name(f"{args.rrd.stem}-{name}.rrd"),
                              [(name, r)])
        else:
            write_outputs(None, [], args.rrd, named, live=args.live)
    if args.json:
        print(json.dumps({"cases": rows, "steer_max_difference_rad": diff}, indent=2))
    elif not args.quiet:
        print_summary(rows)
        if diff is None:
            print("no steering comparison: the nominal run and at least one other case must "
                  "finish (" + ", ".join(f"{m['scenario']} {m['status']}" for m in rows) + ")")
        else:
            compared = ", ".join(sorted(n for n in finished if n != "gaydon"))
            print(f"largest |δf difference| from the nominal run: {diff:.5f} rad "
                  f"({compared})")
    return exit_code_of(r.status for r in results)

