"""``run`` and ``robustness``: closed-loop runs with their outputs written safely."""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import numpy as np

from tracks import InputError

from .cli import EXIT_OK, ROBUSTNESS_CASES, Interrupted, OutputError, exit_code, exit_code_of
from .metrics import compute_metrics
from .output import atomic_write, check_table_path, check_writable, write_json, write_table
from .progress import progress_wanted
from .runner import Experiment, RunResult, run
from .scenario import load_scenario


def run_view(result: RunResult, name: str | None = None):
    from viz import RunView

    exp = result.experiment
    g = exp.plant.car.geometry
    return RunView(name or exp.scenario.name, exp.track, result.trace.columns(),
                   g.wheelbase, g.track_width, g.lf, g.lr, g.wheel_radius, g.wheel_centre_z,
                   controller=exp.controller_name)


def run_label(exp: Experiment, track: bool = False, controller: bool = False) -> str:
    """``<scenario>[-<track>][-<controller>][-<override hash>]``: the default output
    folder's name, so that runs that differ never share one (the track and controller
    parts appear when they were chosen apart from the scenario)."""
    parts = [exp.scenario.name]
    if track:
        parts.append(exp.track.name)
    if controller:
        parts.append(exp.controller_name)
    digest = exp.scenario.overrides_hash()
    if digest:
        parts.append(digest)
    return "-".join(entity_safe(p) for p in parts)


def entity_safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", text) or "_"


def recording_id(result: RunResult, label: str | None = None) -> str:
    """Unique per run: its label (scenario, track, controller, override hash) and the
    time it started (the recorder adds a random tag too)."""
    started = time.strftime("%Y%m%dT%H%M%S", time.localtime(result.started))
    return f"{label or run_label(result.experiment)}-{started}"


def write_recording(path: Path | None, results: list[tuple[str, RunResult]],
                    live: bool = False, label: str | None = None) -> None:
    """One recording of these runs, written complete to a temporary file and renamed.
    A run may come as its ``RunView`` already (made in a worker process: a RunResult's
    compiled MuJoCo model does not survive pickling)."""
    from viz import RunView, record_runs

    views = [r if isinstance(r, RunView) else run_view(r, name) for name, r in results]
    first = results[0][1]
    rid = None if isinstance(first, RunView) else \
        recording_id(first, label if len(results) == 1 else None)
    if path is None:
        record_runs(views, None, live=live, recording_id=rid)
        return
    atomic_write(path, lambda tmp: record_runs(views, tmp, live=live, recording_id=rid))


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
    for path, option in ((args.rrd, "--rrd"), (args.metrics, "--metrics")):
        if path is not None:
            check_writable(path, option)
    if args.trace is not None:
        check_table_path(args.trace, "--trace")
    exp = Experiment.build(sc, track_override=args.track, controller=args.controller)
    label = run_label(exp, track=args.track is not None, controller=args.controller is not None)
    rrd, metrics_path, trace_path = args.rrd, args.metrics, args.trace
    if rrd is None and metrics_path is None and not args.no_record:
        out_dir = Path("runs") / label
        make_folder(out_dir)
        rrd, metrics_path = out_dir / "run.rrd", out_dir / "metrics.json"
        trace_path = trace_path or out_dir / "trace.parquet"  # what `report` reads
    if args.no_record:
        rrd = None
    result = run(exp, progress=progress_wanted(args.quiet),
                 on_start=None if args.quiet else lambda: _announce(exp))
    metrics = compute_metrics(result)
    if result.error is not None:
        print(f"emrac-sim: {result.error}; the run ended there (status controller_error)",
              file=sys.stderr)
    write_outputs(metrics_path, metrics, rrd, [(sc.name, result)], live=args.live,
                  label=label, trace_path=trace_path)
    if not args.quiet:
        print_summary([metrics])
        for message in result.messages:
            print(f"  MuJoCo: {message}")
        print_paths(metrics=metrics_path, trace=trace_path, recording=rrd)
    return exit_code(result.status)


def print_paths(**paths: Path | None) -> None:
    """One line per output written: ``metrics:   runs/gaydon/metrics.json`` …"""
    for kind, path in paths.items():
        if path is not None:
            hint = f"   (open it with: rerun {path})" if kind == "recording" else ""
            print(f"{kind + ':':10s} {path}{hint}")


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
                  results: list[tuple[str, RunResult]], live: bool = False,
                  label: str | None = None, trace_path: Path | None = None) -> None:
    """Metrics first (they are small and already computed), then the trace table, then
    the recording; a file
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
        if trace_path is not None:
            result = results[0][1]
            try:
                write_table(trace_path, result.trace.to_arrow(controller_units(result)))
            except OSError as exc:
                keep = f"; kept {', '.join(kept)}" if kept else ""
                raise OutputError(f"cannot write the trace {trace_path} ("
                                  f"{exc.strerror or exc}){keep}") from None
            kept.append(str(trace_path))
        if rrd is not None or live:
            try:
                write_recording(rrd, results, live=live, label=label)
            except (OSError, RuntimeError) as exc:
                reason = getattr(exc, "strerror", None) or " ".join(str(exc).split())[:120]
                keep = f"; kept {', '.join(kept)}" if kept else ""
                raise OutputError(f"cannot write the recording {rrd} ({reason}){keep}") \
                    from None
    except KeyboardInterrupt:
        keep = f"kept {', '.join(kept)}" if kept else "nothing was written"
        raise Interrupted(f"interrupted while writing the outputs; {keep}") from None


def controller_units(result: RunResult) -> dict[str, str]:
    """The units of a controller's own columns, from its optional ``record_units()``."""
    units = getattr(result.experiment.controller, "record_units", None)
    return {f"ctrl_{k}": v for k, v in units().items()} if callable(units) else {}


def _announce(exp: Experiment) -> None:
    laps = f"{exp.laps} laps of " if exp.laps > 1 else ""
    print(f"emrac-sim: running {exp.scenario.name}: {laps}{exp.track.name} "
          f"({exp.track.length:.0f} m), {exp.settings.scene.tyres.mode} tyres; Ctrl-C ends the "
          "run and keeps its outputs", file=sys.stderr, flush=True)


COLUMNS = (("scenario", "scenario", "{}"), ("track", "track", "{}"),
           ("controller", "controller", "{}"),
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
    texts = sum(1 for _, _, fmt in columns if fmt == "{}") - 1  # left-aligned text columns
    cells = [[label for _, label, _ in columns]]
    for row in rows:
        cells.append(["–" if row[key] is None else fmt.format(row[key])
                      for key, _, fmt in columns])
    widths = [max(len(r[i]) for r in cells) for i in range(len(columns))]
    for n, r in enumerate(cells):
        print("  ".join(c.rjust(w) if n and i > texts else c.ljust(w)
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
    folders = [Path("runs") / run_label(exp) for exp in experiments]
    make_folder(Path("runs"))  # a case's own folder is made when its run has ended
    results = []
    for exp in experiments:
        results.append(run(exp, progress=progress_wanted(args.quiet)))
        if results[-1].status == "interrupted":
            break
    rows = [compute_metrics(r) for r in results]
    saved = []  # each case's own run folder, as `run` writes it (what `report` reads)
    for folder, r, m in zip(folders, results, rows, strict=False):
        make_folder(folder)
        write_outputs(folder / "metrics.json", m, None, [(m["scenario"], r)],
                      trace_path=folder / "trace.parquet")
        saved.append(folder)
    # The steering comparison counts only runs that finished, against a finished nominal.
    finished = {r.experiment.scenario.name: r for r in results if r.status == "finished"}
    nominal = finished.get("gaydon")
    others = [r for name, r in finished.items() if name != "gaydon"]
    diff = steer_max_difference(nominal, others) if nominal and others else None
    written: list[Path] = []
    if args.rrd is not None or args.live:
        named = [(r.experiment.scenario.name, r) for r in results]
        if args.split:
            for name, r in named:
                path = args.rrd.with_name(f"{args.rrd.stem}-{name}.rrd")
                write_outputs(None, [], path, [(name, r)], label=run_label(r.experiment))
                written.append(path)
        else:
            write_outputs(None, [], args.rrd, named, live=args.live)
            written += [args.rrd] if args.rrd is not None else []
    if args.json:
        print(json.dumps({"cases": rows, "steer_max_difference_rad": diff,
                          "recordings": [str(p) for p in written],
                          "run_folders": [str(p) for p in saved]}, indent=2))
    elif not args.quiet:
        print_summary(rows)
        if diff is None:
            print("no steering comparison: the nominal run and at least one other case must "
                  "finish (" + ", ".join(f"{m['scenario']} {m['status']}" for m in rows) + ")")
        else:
            compared = ", ".join(sorted(n for n in finished if n != "gaydon"))
            print(f"largest |δf difference| from the nominal run: {diff:.5f} rad "
                  f"({compared})")
        for folder in saved:
            print_paths(run=folder)
        for path in written:
            print_paths(recording=path)
    return exit_code_of(r.status for r in results)



def cmd_report(args) -> int:
    from .report import report

    folders = list(args.folders) + [Path("runs") / name for name in args.scenario]
    if not folders:
        raise InputError("report", "give run folders (e.g. runs/gaydon) or --scenario NAME")
    out = args.out or Path("reports") / folders[0].name
    try:
        written = report(folders, out)
    except OSError as exc:  # each file is whole or absent (atomic writes)
        raise OutputError(f"cannot write the report into {out} ({exc.strerror or exc}); "
                          "the figures written before it are kept") from None
    for path in written:
        print_paths(**{"figure" if path.suffix == ".png" else "index": path})
    return EXIT_OK
