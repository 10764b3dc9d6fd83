"""``run`` and ``robustness``: closed-loop runs with their outputs written safely."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from sim.experiment.closed_loop import Experiment, RunResult, run
from sim.experiment.metrics import SUMMARY_COLUMNS, compute_metrics
from sim.experiment.output import (
    Interrupted,
    OutputError,
    check_table_path,
    check_writable,
)
from sim.experiment.progress import progress_wanted
from sim.experiment.saving import outcome_folder, run_label, saved_status, write_outputs
from sim.experiment.scenario import load_scenario
from sim.studies.reproduction import ROBUSTNESS_CASES
from tracks import InputError

from .exits import EXIT_OK, exit_code, exit_code_of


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
    # No --rrd or --metrics: the run folder, which always holds the metrics and (unless
    # --no-trace) the trace; --no-record drops only the recording.
    folder = Path("runs") / label if rrd is None and metrics_path is None else None
    if folder is not None:
        make_folder(folder)
        rrd, metrics_path = folder / "run.rrd", folder / "metrics.json"
        if trace_path is None and not args.no_trace:
            trace_path = folder / "trace.parquet"  # what `report` reads
    if args.no_record:
        rrd = None
    result = run(exp, progress=progress_wanted(args.quiet),
                 on_start=None if args.quiet else lambda: _announce(exp))
    metrics = compute_metrics(result)
    if result.error is not None:
        print(f"emrac-sim: {result.error}; the run ended there (status controller_error)",
              file=sys.stderr)
    if folder is not None:
        rrd, metrics_path, trace_path = divert(folder, result.status, rrd, metrics_path,
                                               trace_path)
    write_outputs(metrics_path, metrics, rrd, [(sc.name, result)], live=args.live,
                  label=label, trace_path=trace_path)
    if not args.quiet:
        print_summary([metrics])
        for message in result.messages:
            print(f"  MuJoCo: {message}")
        print_paths(metrics=metrics_path, trace=trace_path, recording=rrd)
    return exit_code(result.status)


def divert(folder: Path, status: str, *paths: Path | None) -> list[Path | None]:
    """The run folder's output paths, moved beside it when the folder holds a more
    complete run (``outcome_folder``): one line on stderr says where, and that the
    folder keeps what it had."""
    target = outcome_folder(folder, status)
    if target == folder:
        return list(paths)
    try:
        target.mkdir(exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {target} ({exc.strerror or exc}) for this "
                          f"{status} run; {folder} keeps its {saved_status(folder)} run"
                          ) from None
    print(f"emrac-sim: this run ended {status}: its outputs are in {target}/; {folder}/ "
          f"keeps the {saved_status(folder)} run's", file=sys.stderr)
    return [p if p is None or p.parent != folder else target / p.name for p in paths]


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


def _announce(exp: Experiment) -> None:
    laps = f"{exp.laps} laps of " if exp.laps > 1 else ""
    print(f"emrac-sim: running {exp.scenario.name}: {laps}{exp.track.name} "
          f"({exp.track.length:.0f} m), {exp.settings.scene.tyres.mode} tyres; Ctrl-C ends the "
          "run and keeps its outputs", file=sys.stderr, flush=True)


def print_summary(rows: list[dict], columns=SUMMARY_COLUMNS) -> None:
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
        metrics_path, trace_path = divert(folder, r.status, folder / "metrics.json",
                                          folder / "trace.parquet")
        write_outputs(metrics_path, m, None, [(m["scenario"], r)], trace_path=trace_path)
        saved.append(metrics_path.parent)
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
    from sim.studies.report import report

    folders = list(args.folders) + [Path("runs") / name for name in args.scenario]
    if not folders:
        raise InputError("report", "give run folders (e.g. runs/gaydon) or --scenario NAME")
    out = args.out or Path("runs") / "reports" / folders[0].name
    if args.experiments:
        from sim.studies.claims import EXPERIMENTS_FOLDER, run_experiments
        from sim.studies.report import SavedRun

        for folder in folders:  # refuse a missing run before two minutes of experiments
            SavedRun.load(folder)
        for folder, option in ((out, "--out"), (EXPERIMENTS_FOLDER, "--experiments")):
            try:  # and an unwritable output folder too
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise InputError(option, f"cannot create {folder} ({exc.strerror or exc})") \
                    from None
            check_writable(folder / "index.md", option)
        try:
            run_experiments(EXPERIMENTS_FOLDER, progress=lambda text: print(
                f"emrac-sim: {text}", file=sys.stderr, flush=True))
        except KeyboardInterrupt:
            raise Interrupted("interrupted while running the claims' experiments; the "
                              f"finished ones are kept in {EXPERIMENTS_FOLDER}") from None
    try:
        written = report(folders, out)
    except KeyboardInterrupt:  # each figure is whole or absent (atomic writes)
        raise Interrupted(f"interrupted while drawing the report; the figures written "
                          f"before it are kept in {out}") from None
    except OSError as exc:  # each file is whole or absent (atomic writes)
        raise OutputError(f"cannot write the report into {out} ({exc.strerror or exc}); "
                          "the figures written before it are kept") from None
    for path in written:
        print_paths(**{"figure" if path.suffix == ".png" else "index": path})
    return EXIT_OK
