"""``emrac-sim report``: the thesis's figures (5.3, 5.6–5.9) and the reproduction table
from saved runs. It reads run folders (``metrics.json`` and ``trace.parquet``, as
``emrac-sim run`` and ``robustness`` write them) and never steps a simulation."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from sim.experiment.metrics import SUMMARY_COLUMNS
from sim.experiment.output import atomic_write
from tracks import InputError

from .claims import EXPERIMENTS, EXPERIMENTS_FOLDER, explain, read_experiments
from .reproduction import ROBUSTNESS_CASES, claims
from .saved import SavedRun

RED, BLUE, ORANGE, GREY, GREEN = "#d62728", "#1f77b4", "#ff7f0e", "#7f7f7f", "#2ca02c"
CASE_COLOURS = {"gaydon-no-actuator": GREEN, "gaydon": BLUE, "gaydon-slow-actuator": RED}
OFFSET_MAGNIFICATION = 50.0  # the path inset's lateral offsets, magnified
STATES = (("vy", "lateral velocity vy (m/s)"), ("rz", "yaw rate rz (rad/s)"),
          ("eta_e", "lateral error ηe (m)"), ("dpsi", "heading error Δψ (rad)"),
          ("delta", "actuator state δa (rad)"))


def _figure(rows: int, cols: int = 1, height: float = 2.2, width: float = 10.0):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, figsize=(width, height * rows), squeeze=False,
                             constrained_layout=True)
    return fig, axes


def _legend(ax, fontsize: float = 8) -> None:
    """The legend above the axes, in one row outside the plotted area: it never hides a
    curve, whatever the run's data do."""
    handles, _ = ax.get_legend_handles_labels()
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncols=len(handles),
              fontsize=fontsize, frameon=False, borderaxespad=0.1)


def _mark_zoom(ax, inset) -> None:
    """The enlarged region as a box, without the connector lines that would cross the
    plot's curves; the inset's title names the box."""
    x0, x1 = inset.get_xlim()
    y0, y1 = inset.get_ylim()
    ax.indicate_inset((x0, y0, x1 - x0, y1 - y0), edgecolor="black")


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def figure_5_3(run: SavedRun, path: Path) -> None:
    """Desired curvature and speed along the track (and the speed driven)."""
    c = run.columns
    fig, ax = _figure(2)
    ax[0, 0].plot(c["s"], c["kappa_des"], color=GREY)
    ax[0, 0].set_ylabel("κdes (1/m)")
    ax[1, 0].plot(c["s"], c["speed_des"], color=GREY, label="desired vdes")
    ax[1, 0].plot(c["s"], c["vx"], color=BLUE, lw=0.8, label="driven vx")
    ax[1, 0].set_ylabel("speed (m/s)")
    ax[1, 0].set_xlabel("distance along the track s (m)")
    _legend(ax[1, 0])
    fig.suptitle(f"{run.name}: desired curvature and speed (cf. thesis fig. 5.3)")
    _save(fig, path)


def figure_5_6(run: SavedRun, path: Path) -> bool:
    """The EMRAC states against the reference model; False when the run has none."""
    c = run.columns
    n = sum(f"ctrl_x_{i}" in c for i in range(5))
    if n == 0 or "ctrl_xm_0" not in c:
        return False
    fig, ax = _figure(n, height=1.7)
    for i, (_, label) in enumerate(STATES[:n]):
        a = ax[i, 0]
        a.plot(c["time"], c[f"ctrl_xm_{i}"], color=RED, lw=1.0, label="reference model")
        a.plot(c["time"], c[f"ctrl_x_{i}"], color=BLUE, lw=0.8, label="vehicle")
        a.set_ylabel(label, fontsize=8)
    _legend(ax[0, 0])
    ax[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{run.name}: EMRAC states against the reference model (cf. fig. 5.6)")
    _save(fig, path)
    return True


def desired_path(c: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The desired path's points beside the car, from the car's position, its offset d
    and the path's heading ψ − Δψ (the projection each tick)."""
    heading = c["yaw"] - c["heading_error"]
    d = c["lateral_offset"]
    return c["x"] + d * np.sin(heading), c["y"] - d * np.cos(heading)


def figure_5_7(run: SavedRun, path: Path) -> None:
    """(a) the desired and driven path, with the tightest corner enlarged; (b) κdes,
    κref and the driven κ, with the curvature peak enlarged."""
    c = run.columns
    px, py = desired_path(c)
    fig, ax = _figure(1, 2, height=5.0, width=13.0)
    a, b = ax[0, 0], ax[0, 1]
    a.plot(px, py, color=GREY, lw=2.0, label="desired path")
    a.plot(c["x"], c["y"], color=BLUE, lw=0.8, label="driven path")
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("x (m)")
    a.set_ylabel("y (m)")
    _legend(a, 9)
    # The tightest corner, its offsets magnified: centimetres do not show at corner scale.
    peak = int(np.argmax(np.abs(c["kappa_des"])))
    window = 40.0  # m around the tightest point
    gain = OFFSET_MAGNIFICATION
    inset = a.inset_axes([0.56, 0.56, 0.42, 0.42])
    inset.plot(px, py, color=GREY, lw=3.0)
    inset.plot(px + gain * (c["x"] - px), py + gain * (c["y"] - py), color=BLUE, lw=1.0)
    inset.set_xlim(c["x"][peak] - window, c["x"][peak] + window)
    inset.set_ylim(c["y"][peak] - window, c["y"][peak] + window)
    inset.set_aspect("equal")
    inset.tick_params(labelsize=6)
    inset.set_title(f"the boxed corner, offset ×{gain:g}", fontsize=7)
    _mark_zoom(a, inset)
    t = c["time"]
    b.plot(t, c["kappa_des"], color=GREY, lw=2.0, label="κdes")
    b.plot(t, c["kappa_ref"], color=RED, lw=0.8, label="κref")
    b.plot(t, c["kappa_driven"], color=BLUE, lw=0.8, label="κ driven, rz/vx")
    b.set_xlabel("time (s)")
    b.set_ylabel("curvature (1/m)")
    _legend(b)
    inset = b.inset_axes([0.08, 0.62, 0.35, 0.33])
    # around the middle of the peak's plateau, on the scale of the peak
    plateau = np.flatnonzero(np.abs(c["kappa_des"]) >= 0.98 * abs(c["kappa_des"][peak]))
    middle = int(plateau[len(plateau) // 2])
    near = slice(max(0, middle - int(4 / run.period)), middle + int(4 / run.period))
    for key, colour, width in (("kappa_des", GREY, 2.0), ("kappa_ref", RED, 0.8),
                               ("kappa_driven", BLUE, 0.8)):
        inset.plot(t[near], c[key][near], color=colour, lw=width)
    k_peak = c["kappa_des"][peak]
    inset.set_ylim(sorted((0.7 * k_peak, 1.15 * k_peak)))
    inset.tick_params(labelsize=6)
    inset.set_title("the boxed curvature peak", fontsize=7)
    _mark_zoom(b, inset)
    fig.suptitle(f"{run.name}: path and curvature (cf. fig. 5.7)")
    _save(fig, path)


def figure_5_8(run: SavedRun, path: Path) -> None:
    """The steering command and applied angle, and the switching action ‖φN‖."""
    c = run.columns
    fig, ax = _figure(2)
    ax[0, 0].plot(c["time"], c["steer_cmd"], color=ORANGE, lw=0.8, label="δf commanded")
    ax[0, 0].plot(c["time"], c["steer_applied"], color=BLUE, lw=0.8, label="δf applied")
    ax[0, 0].set_ylabel("δf (rad)")
    _legend(ax[0, 0])
    if "ctrl_phi" in c:
        ax[1, 0].plot(c["time"], np.abs(c["ctrl_phi"]), color="#9467bd", lw=0.8)
    else:
        ax[1, 0].text(0.5, 0.5, "no switching action in this controller", ha="center",
                      transform=ax[1, 0].transAxes)
    ax[1, 0].set_ylabel("‖φN‖ (rad)")
    ax[1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{run.name}: steering and switching action (cf. fig. 5.8)")
    _save(fig, path)


def figure_5_9(cases: dict[str, SavedRun], path: Path) -> None:
    """The three actuator cases: δf and ηxt overlaid, and their differences from the
    nominal run (so that 'virtually identical' can be seen)."""
    fig, ax = _figure(2, 2, height=3.0, width=13.0)
    nominal = cases["gaydon"].columns
    for name in ROBUSTNESS_CASES:
        c = cases[name].columns
        colour = CASE_COLOURS[name]
        ax[0, 0].plot(c["time"], c["steer_applied"], color=colour, lw=0.8, label=name)
        ax[1, 0].plot(c["time"], c["cross_track_error"], color=colour, lw=0.8, label=name)
        if name != "gaydon":
            n = min(len(c["time"]), len(nominal["time"]))
            for row, key in ((0, "steer_applied"), (1, "cross_track_error")):
                ax[row, 1].plot(c["time"][:n], c[key][:n] - nominal[key][:n], color=colour,
                                lw=0.8, label=f"{name} − gaydon")
    ax[0, 0].set_ylabel("δf applied (rad)")
    ax[1, 0].set_ylabel("ηxt (m)")
    ax[0, 1].set_ylabel("Δδf (rad)")
    ax[1, 1].set_ylabel("Δηxt (m)")
    for a in ax[1]:
        a.set_xlabel("time (s)")
    for a in ax.ravel():
        _legend(a, 7)
    fig.suptitle("the three actuator cases (cf. fig. 5.9): overlaid, and their differences "
                 "from the nominal run")
    _save(fig, path)


def figure_claims(runs: dict, path: Path) -> None:
    """What decides the two unheld claims, from the claims' experiments: (a) EMRAC's ηe
    peak over LQR's per corner, with nothing and with something to adapt to; (b) per
    corner, how far the rear slip puts the body-axis look-ahead point inside the path
    (|αr|·dla) against the mean |ηxt|, on the shipped tyres and on tyres twice as stiff;
    (c) ηxt along the track with the look-ahead point on the body axis and along the rear
    axle's and the CG's velocity."""
    from .claims import HEAVY_MODEL, STIFF_TYRES
    from .reproduction import corners, peak_ratios, rear_slip_lead

    fig, ax = _figure(1, 3, height=3.6, width=15.0)
    a, b, c = ax[0]
    base = runs["gaydon"]
    for offset, (label, adaptive, fixed, colour) in enumerate((
            ("shipped model", "gaydon", "lqr", GREY),
            (f"model mass ×{HEAVY_MODEL:g}", "heavy-model", "heavy-model-lqr", BLUE))):
        ratios = peak_ratios(runs[adaptive].columns, runs[fixed].columns, base.period)
        x = np.arange(1, len(ratios) + 1) + 0.2 * (2 * offset - 1)
        a.bar(x, ratios, width=0.4, color=colour, label=label)
    a.axhline(1.0, color="black", lw=0.6)
    a.set_xlabel("corner")
    a.set_ylabel("EMRAC's ηe peak / LQR's")
    a.set_title("(a) what adaptation does, corner to corner", fontsize=9)
    a.set_ylim(0.0, 1.2)
    a.legend(fontsize=7, frameon=False, loc="upper right", ncols=2)
    for offset, (label, name, colour) in enumerate((
            ("shipped tyres", "lqr", BLUE), (f"tyres ×{STIFF_TYRES:g} stiff", "stiff-tyres-lqr",
                                             ORANGE))):
        r = runs[name]
        lead = rear_slip_lead(r.columns, r.period, r.lr, r.lookahead_distance)
        x = np.arange(1, len(lead) + 1) + 0.2 * (2 * offset - 1)
        b.bar(x, [v for v, _ in lead], width=0.4, color=colour, alpha=0.5,
              label=f"|αr|·dla, {label}")
        b.plot(x, [v for _, v in lead], "o", color=colour, label=f"|ηxt|, {label}")
    b.set_xlabel("corner (its middle half; LQR)")
    b.set_ylabel("m")
    b.set_title("(b) the rear slip's offset and the wide running", fontsize=9)
    b.legend(fontsize=7, frameon=False)
    for axis in (a, b):
        axis.set_xticks(range(1, len(corners(base.columns, base.period)) + 1))
    for name, label, colour in (("gaydon", "body axis", BLUE),
                                ("rear-axle", "rear axle's velocity", GREEN),
                                ("velocity", "CG's velocity", RED)):
        col = runs[name].columns
        c.plot(col["s"], col["cross_track_error"], color=colour, lw=0.8, label=label)
    for corner in corners(base.columns, base.period):
        if corner.direction < 0:
            s0, s1 = base.columns["s"][corner.start], base.columns["s"][corner.stop - 1]
            c.axvspan(s0, s1, color=GREY, alpha=0.15, lw=0)
    c.axhline(0.0, color="black", lw=0.6)
    c.set_xlabel("s (m); right-hand corners shaded")
    c.set_ylabel("ηxt (m; > 0 inside a right-hand corner)")
    c.set_title("(c) the look-ahead point's line", fontsize=9)
    c.legend(fontsize=7, frameon=False, loc="lower left")
    fig.suptitle("what decides the two unheld claims (the claims' experiments)")
    _save(fig, path)


# the summary table's metric columns (the run's names and speed go elsewhere)
METRIC_ROWS = tuple(c for c in SUMMARY_COLUMNS if c[0] not in ("scenario", "track", "controller",
                                                       "real_time_factor"))


def report(folders: list[Path], out: Path,
           experiments: Path = EXPERIMENTS_FOLDER) -> list[Path]:
    """Write the figures and ``index.md`` for these run folders into ``out``; the first
    folder is the run the single-run figures show. The claims' "what decides it" comes
    from the claims' experiments under ``experiments`` (``sim.studies.claims``) where all
    of them are there. Returns the files written."""
    runs = [SavedRun.load(f) for f in folders]  # every folder checked before drawing
    explained = read_experiments(experiments)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("--out", f"cannot create {out} ({exc.strerror or exc})") from None
    main = runs[0]
    written = []

    def target(name: str) -> Path:
        written.append(out / name)
        return out / name

    figure_5_3(main, target("fig5_3_curvature_speed.png"))
    if figure_5_6(main, out / "fig5_6_states.png"):
        written.append(out / "fig5_6_states.png")
    figure_5_7(main, target("fig5_7_path_curvature.png"))
    figure_5_8(main, target("fig5_8_steering.png"))
    by_name = {r.name: r for r in runs}
    have_cases = all(name in by_name for name in ROBUSTNESS_CASES)
    if have_cases:
        figure_5_9({n: by_name[n] for n in ROBUSTNESS_CASES},
                   target("fig5_9_actuator_cases.png"))
    cases = {n: by_name[n].columns for n in ROBUSTNESS_CASES} if have_cases else None
    if explained is not None:
        figure_claims(explained, target("claims_experiments.png"))
    table = claims(main.columns, main.period, cases)
    if main.name == "gaydon":
        table = explain(table, explained, cases)
    else:  # the experiments vary gaydon: their figures say nothing of another run
        table = [replace(c, decides="the claims' experiments vary `gaydon`: a report on "
                         "`runs/gaydon` gives it") for c in table]
    index = out / "index.md"
    text = _index(runs, main, [p.name for p in written], table, have_cases,
                  explained, experiments)
    atomic_write(index, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    written.append(index)
    return written


def markdown_cell(text: str) -> str:
    return text.replace("|", "\\|")


def _index(runs: list[SavedRun], main: SavedRun, figures: list[str], table, have_cases,
           explained=None, experiments: Path = EXPERIMENTS_FOLDER) -> str:
    lines = [f"# Report: {main.name} ({main.metrics.get('track', '?')}, "
             f"{main.metrics.get('controller', '?')})", "",
             "Made by `emrac-sim report` from the saved runs " +
             ", ".join(f"`{r.folder}`" for r in runs) + ".", "", "## Metrics", ""]
    lines.append("| | " + " | ".join(r.name for r in runs) + " |")
    lines.append("| --- |" + " --- |" * len(runs))
    for key, label, fmt in METRIC_ROWS:
        cells = ["–" if r.metrics.get(key) is None else fmt.format(r.metrics[key])
                 for r in runs]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", f"## The thesis's claims (§5.4) on {main.name}", "",
              "| claim | measured | | what decides it |", "| --- | --- | --- | --- |"]
    lines += [f"| {c.claim} | {markdown_cell(c.measured)} | {c.mark} | "
              f"{markdown_cell(c.decides)} |" for c in table]
    lines += ["", "## The claims' experiments", ""]
    if explained is None:
        lines += [f"(Not in `{experiments}`: `emrac-sim report --experiments` runs them.)"]
    else:
        lines += [f"Each changes one thing against `gaydon` (EMRAC, Magic Formula tyres), read "
                  f"from `{experiments}/NAME/`; the \"what decides it\" column is from these.",
                  "", "| run | what it changes | status | ηxt RMS m | ηe max m |",
                  "| --- | --- | --- | --- | --- |"]
        for spec in EXPERIMENTS:
            r = explained[spec.name]
            xt = np.asarray(r.columns["cross_track_error"])
            eta = r.columns.get("ctrl_x_2")
            lines.append(f"| `{spec.name}` | {spec.changes} | {r.status} | "
                         f"{float(np.sqrt(np.mean(xt * xt))):.4f} | "
                         + ("–" if eta is None else f"{float(np.max(np.abs(eta))):.4f}") + " |")
    lines += ["", "## Figures", ""]
    titles = {"fig5_3": "Desired curvature and speed (fig. 5.3)",
              "fig5_6": "States against the reference model (fig. 5.6)",
              "fig5_7": "Path and curvature (fig. 5.7)",
              "fig5_8": "Steering and switching action (fig. 5.8)",
              "fig5_9": "The three actuator cases (fig. 5.9)",
              "claims": "What decides the two unheld claims (the claims' experiments)"}
    for name in figures:
        title = titles[name.split("_")[0] if name.startswith("claims") else name[:6]]
        lines += [f"### {title}", "", f"![{title}]({name})", ""]
    if "fig5_6_states.png" not in figures:
        lines += ["(No fig. 5.6: this controller has no reference model.)", ""]
    if not have_cases:
        lines += ["(No fig. 5.9: give the runs of " + ", ".join(ROBUSTNESS_CASES) +
                  " too, e.g. the folders `emrac-sim robustness` writes.)", ""]
    return "\n".join(lines)
