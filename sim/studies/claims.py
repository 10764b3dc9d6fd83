"""The claims' experiments: the runs that say what decides each §5.4 claim.

The reproduction table (``sim.studies.reproduction``) says whether each claim holds on a
run; these runs change one thing each against the shipped ``gaydon`` experiment, so that
the difference deciding a claim can be read off their traces:

- ``lqr``: the same plant without adaptation (EMRAC's own design, adaptation off);
- ``heavy-model`` / ``heavy-model-lqr``: a model mismatch that gives adaptation work (the
  controller's model 1.5× the car's mass), with and without adaptation; ``heavier-model``
  (and its LQR) at 2×, where the mismatch outweighs the corners' differences;
- ``rear-axle``: the look-ahead point along the rear axle's velocity vector instead of
  the body axis (``lookahead.direction``);
- ``velocity``: the look-ahead point along the CG's velocity vector;
- ``stiff-tyres-lqr``: the plant rung that halves the rear slip angle (the shipped
  ``beyond-stiff-tyres``: the tyre file's LKY = 2, both axles twice as stiff, the same
  grip), driven by LQR like the ``lqr`` run it is compared with.

``run_experiments`` drives them into ``runs/claims/<name>/`` (``metrics.json`` and
``trace.parquet``, as ``emrac-sim run`` writes them); ``read_experiments`` reads them back
with the settings they ran with (rebuilt from the fixed scenario and overrides, so the
planner's look-ahead law and lr are known exactly); ``explain`` writes each claim's "what
decides it" from their figures. ``emrac-sim report --experiments`` does all three.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from emrac import LookAheadPlanner
from sim.experiment.closed_loop import Experiment, run
from sim.experiment.metrics import compute_metrics
from sim.experiment.saving import write_outputs
from sim.experiment.scenario import load_scenario
from tracks import InputError

from .reproduction import (
    Claim,
    corners,
    cuts_corners,
    eta_peaks,
    falls,
    high_frequency_share,
    model_error_rms,
    peak_ratios,
    rear_slip_lead,
    right_corner_sides,
)
from .saved import SavedRun

EXPERIMENTS_FOLDER = Path("runs") / "claims"
NOMINAL_MASS = 1600.0  # kg: the car, and the shipped model's mass
HEAVY_MODEL = 1.5  # the controller's mass × this: a model mismatch adaptation can work on
HEAVIER_MODEL = 2.0  # where the mismatch outweighs the corners (LQR spins there)
# The plant rung that halves the rear slip angle: both axles twice as stiff, the same
# grip (the beyond-stiff-tyres scenario's tyre file). LQR drives it and its shipped-tyre
# twin, so the plant is the only difference: no adaptation moves either run's gains.
STIFF_TYRES = 2.0


@dataclass(frozen=True)
class ClaimRun:
    """One run of the claims' experiments: ``name`` (its folder), the scenario, the
    overrides (``controller`` among them where it is not EMRAC) and what it changes."""

    name: str
    changes: str
    overrides: dict = field(default_factory=dict)
    scenario: str = "gaydon"


def _heavy(scale: float) -> dict:
    return {"nominal_model.mass": NOMINAL_MASS * scale}


EXPERIMENTS = (
    ClaimRun("gaydon", "nothing: the shipped experiment (look-ahead on the body axis)"),
    ClaimRun("lqr", "no adaptation (EMRAC's own design, adaptation off)",
             {"controller": "lqr"}),
    ClaimRun("heavy-model", f"the controller's model {HEAVY_MODEL:g}× the car's mass",
             _heavy(HEAVY_MODEL)),
    ClaimRun("heavy-model-lqr", f"the controller's model {HEAVY_MODEL:g}× the car's mass, "
             "no adaptation", {**_heavy(HEAVY_MODEL), "controller": "lqr"}),
    ClaimRun("heavier-model", f"the controller's model {HEAVIER_MODEL:g}× the car's mass",
             _heavy(HEAVIER_MODEL)),
    ClaimRun("heavier-model-lqr", f"the controller's model {HEAVIER_MODEL:g}× the car's "
             "mass, no adaptation", {**_heavy(HEAVIER_MODEL), "controller": "lqr"}),
    ClaimRun("rear-axle", "the look-ahead point along the rear axle's velocity "
             "(`lookahead.direction = \"rear-axle\"`)", {"lookahead.direction": "rear-axle"}),
    ClaimRun("velocity", "the look-ahead point along the CG's velocity "
             "(`lookahead.direction = \"velocity\"`)", {"lookahead.direction": "velocity"}),
    ClaimRun("stiff-tyres-lqr", f"the plant's tyres {STIFF_TYRES:g}× as stiff (.tir LKY; "
             "same grip: `beyond-stiff-tyres`), no adaptation", {"controller": "lqr"},
             scenario="beyond-stiff-tyres"),
)


@dataclass
class ExperimentRun:
    """A claims' experiment read back: its columns, period, status, lr and dla(vx)."""

    spec: ClaimRun
    columns: dict[str, np.ndarray]
    period: float
    status: str
    lr: float
    lookahead_distance: Callable[[np.ndarray], np.ndarray]


def _scenario(spec: ClaimRun):
    return load_scenario(spec.scenario, spec.overrides)


def run_experiments(root: Path = EXPERIMENTS_FOLDER,
                    progress: Callable[[str], None] | None = None) -> list[Path]:
    """Drive every experiment into ``root/<name>/``; returns the folders written."""
    written = []
    for spec in EXPERIMENTS:
        if progress is not None:
            progress(f"claims' experiment {spec.name}: {spec.changes}")
        result = run(Experiment.build(_scenario(spec)))
        if result.status == "interrupted":
            raise KeyboardInterrupt
        folder = root / spec.name
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(folder, f"cannot create it ({exc.strerror or exc})") from None
        write_outputs(folder / "metrics.json", compute_metrics(result), None,
                      [(spec.name, result)], trace_path=folder / "trace.parquet")
        written.append(folder)
    return written


def read_experiments(root: Path = EXPERIMENTS_FOLDER) -> dict[str, ExperimentRun] | None:
    """The experiments' runs under ``root``, by name; None unless all of them are there."""
    if not all((root / s.name / "trace.parquet").is_file() for s in EXPERIMENTS):
        return None
    out = {}
    for spec in EXPERIMENTS:
        saved = SavedRun.load(root / spec.name)
        st = _scenario(spec).settings
        planner = LookAheadPlanner(st.lookahead, st.nominal_model.lr, 1.0)
        dla = np.vectorize(planner.lookahead_distance, otypes=[float])  # the planner's own
        out[spec.name] = ExperimentRun(spec, saved.columns, saved.period,
                                       saved.metrics["status"], planner.lr, dla)
    return out


def _seq(values, digits: int = 3) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in values)


def _sides(sides: list[tuple[float, float]]) -> str:
    return "; ".join(f"{a:+.3f} / {b:+.3f}" for a, b in sides)


def _rms(r: ExperimentRun) -> float:
    xt = np.asarray(r.columns["cross_track_error"])
    return float(np.sqrt(np.mean(np.square(xt))))


def _max_abs(r: ExperimentRun, key: str) -> float:
    return float(np.max(np.abs(r.columns[key]))) if key in r.columns else math.nan


def _eta_max(r: ExperimentRun) -> str:
    """max |ηe|, or how the run ended where it did not finish."""
    return r.status if r.status != "finished" else f"{_max_abs(r, 'ctrl_x_2'):.4f} m"


def _smooth_share(r: ExperimentRun) -> float:
    """% of δf's variance above 2 Hz after the first corner (the claim's figure)."""
    found = corners(r.columns, r.period)
    after = found[0].stop if found else 0
    return 100 * high_frequency_share(np.asarray(r.columns["steer_applied"])[after:],
                                      r.period)


def _trend(values: list[float]) -> str:
    """Falling, falling overall (and where it rises), or not falling."""
    if falls(values):
        return "falling"
    rises = [str(i + 2) for i, (a, b) in enumerate(zip(values, values[1:], strict=False))
             if b > a]
    if values and values[-1] < values[0]:
        return "falling overall; rising into corner " + ", ".join(rises)
    return "not falling"


def decisions(runs: dict[str, ExperimentRun],
              cases: dict[str, dict[str, np.ndarray]] | None = None) -> dict[str, str]:
    """Each claim's "what decides it", keyed by the claim's text, from the experiments'
    figures (and the three actuator cases where given)."""
    base, lqr = runs["gaydon"], runs["lqr"]
    heavy, heavy_lqr = runs["heavy-model"], runs["heavy-model-lqr"]
    heavier, heavier_lqr = runs["heavier-model"], runs["heavier-model-lqr"]
    period = base.period
    mass = f"mass ×{HEAVY_MODEL:g} in the model"
    out: dict[str, str] = {}

    out["ηe stays below 0.1 m"] = (
        f"the design, not adaptation: max |ηe| without adaptation {_eta_max(lqr)}; with "
        f"the {mass}, EMRAC {_eta_max(heavy)}, without {_eta_max(heavy_lqr)}")

    same = peak_ratios(base.columns, lqr.columns, period)
    worked = peak_ratios(heavy.columns, heavy_lqr.columns, period)
    peaks = eta_peaks(heavier.columns, period)
    out["its peak falls corner to corner"] = (
        "whether there is a model error to adapt to: the peaks follow the corners' "
        "severity (without "
        f"adaptation {_seq(eta_peaks(lqr.columns, period), 4)} m); EMRAC's over LQR's per "
        f"corner {_seq(same)} on the shipped plant, {_seq(worked)} with the {mass} ("
        f"{_trend(worked)}); "
        f"with ×{HEAVIER_MODEL:g} EMRAC's own peaks {_seq(peaks, 4)} m "
        f"({'fall' if falls(peaks) else 'do not fall'}; LQR {heavier_lqr.status})")

    errors = model_error_rms(lqr.columns, period)
    first = bool(errors) and errors[0] == max(errors) and errors[-1] < errors[0]
    out["the model errors are largest in the first corner, then shrink"] = (
        "the corners, not learning: without adaptation ηe − ηe,m RMS per corner "
        f"{_seq(errors, 5)} m ({'it holds without adaptation too' if first else 'not so'}); "
        f"with the {mass}, EMRAC {_seq(model_error_rms(heavy.columns, period), 5)}, "
        f"without {_seq(model_error_rms(heavy_lqr.columns, period), 5)} m")

    out["‖φN‖ stays ≤ 0.02"] = (
        f"the size of the model error: max ‖φN‖ {_max_abs(base, 'ctrl_phi'):.4f} rad here, "
        f"{_max_abs(heavy, 'ctrl_phi'):.4f} rad with the {mass}, "
        f"{_max_abs(heavier, 'ctrl_phi'):.4f} rad with ×{HEAVIER_MODEL:g}")

    out["δf is smooth after the first corner"] = (
        f"the look-ahead's smooth κref, not adaptation: {_smooth_share(lqr):.3f} % above "
        f"2 Hz without adaptation, {_smooth_share(heavy):.3f} % with the {mass}")

    robust = "the three actuator cases give virtually identical ηxt and δf"
    if cases:
        eta = [float(np.max(np.abs(c["ctrl_x_2"]))) for c in cases.values()
               if "ctrl_x_2" in c]
        out[robust] = (
            "the look-ahead geometry sets ηxt and κref; the delay reaches only the inner "
            f"loop: max |ηe| {_seq(eta, 4)} m across {', '.join(cases)}")
    else:
        out[robust] = "needs the three actuator cases' runs too (`emrac-sim robustness`)"

    lead = rear_slip_lead(base.columns, period, base.lr, base.lookahead_distance)
    option, velocity, stiff = runs["rear-axle"], runs["velocity"], runs["stiff-tyres-lqr"]
    sides = right_corner_sides(option.columns, period)
    lqr_lead = rear_slip_lead(lqr.columns, period, lqr.lr, lqr.lookahead_distance)
    stiff_lead = rear_slip_lead(stiff.columns, period, stiff.lr, stiff.lookahead_distance)
    verdict = "cuts every right-hand corner" if cuts_corners(sides) else \
        "no longer wide" if sum(a + b for a, b in sides) > 0 else "still wide"
    out["the look-ahead cuts corners: ηxt > 0 entering a right-hand corner, < 0 leaving it"] = (
        "where the look-ahead point lies, which the rear slip turns inside the path: on the "
        "body axis the rear slip angle puts it "
        f"|αr|·dla {_seq([a for a, _ in lead])} m inside the path per corner (|ηxt| there "
        f"{_seq([x for _, x in lead])} m); along the rear axle's velocity ηxt RMS "
        f"{_rms(option):.4f} m against {_rms(base):.4f} m, entry / exit "
        f"{_sides(sides)} m ({verdict}); along the CG's velocity {_rms(velocity):.4f} m; "
        f"tyres {STIFF_TYRES:g}× as stiff (LQR) take |αr|·dla from "
        f"{_seq([a for a, _ in lqr_lead])} to {_seq([a for a, _ in stiff_lead])} m and "
        f"|ηxt| from {_seq([x for _, x in lqr_lead])} to {_seq([x for _, x in stiff_lead])} m")
    return out


def explain(table: list[Claim], runs: dict[str, ExperimentRun] | None,
            cases: dict[str, dict[str, np.ndarray]] | None = None) -> list[Claim]:
    """The claims with their "what decides it" filled from the experiments' runs (or
    naming the command that makes them, when they are not there)."""
    if runs is None:
        missing = "needs the claims' experiments: `emrac-sim report --experiments`"
        return [replace(c, decides=missing) for c in table]
    found = decisions(runs, cases)
    return [replace(c, decides=found.get(c.claim, "")) for c in table]
