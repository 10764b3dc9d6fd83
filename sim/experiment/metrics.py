"""Run metrics (definitions in docs/design.md), computed from the trace."""

from __future__ import annotations

import math

import numpy as np

from emrac.interface import CONTROLLER_METRICS, controller_metrics

from .closed_loop import RunResult
from .trace import SCALARS, Trace

ACCEL_WINDOW = 0.1  # s: lateral acceleration maxima are of its moving average over this
FAILURES = ("left_road", "spun")  # the statuses that report where the run failed


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if len(a) else 0.0


def _max_abs(a: np.ndarray) -> float:
    return float(np.max(np.abs(a))) if len(a) else 0.0


def _moving_average(a: np.ndarray, n: int) -> np.ndarray:
    if len(a) <= n or n <= 1:
        return a
    return np.convolve(a, np.ones(n) / n, mode="valid")


def nees_bounds(states: int, probability: float = 0.95) -> tuple[float, float]:
    """The two-sided ``probability`` interval of a χ² with ``states`` degrees of freedom:
    where a consistent filter's NEES lies that share of the time."""
    from scipy.stats import chi2

    tail = 0.5 * (1.0 - probability)
    return float(chi2.ppf(tail, states)), float(chi2.ppf(1.0 - tail, states))


def estimation_metrics(tr: Trace) -> dict | None:
    """The estimate's errors against the truth (vy, heading, and the position across the
    car: the lateral error the planner sees) and the filter's consistency: the share of
    ticks whose NEES lies inside the 95 % χ² bounds; None without sensors."""
    if tr.sensing is None or not tr.ticks:
        return None
    from sim.sensing.estimators import STATE

    yaw = tr["yaw"]
    heading = np.angle(np.exp(1j * (tr["est_yaw"] - yaw)))
    ex, ey = tr["est_x"] - tr["x"], tr["est_y"] - tr["y"]
    lateral = -ex * np.sin(yaw) + ey * np.cos(yaw)
    vy = tr["est_vy"] - tr["vy"]
    eps = tr["nees"]
    lo, hi = nees_bounds(len(STATE))
    finite = np.isfinite(eps)
    return {
        "vy_error_rms_mps": _rms(vy), "vy_error_max_mps": _max_abs(vy),
        "heading_error_rms_rad": _rms(heading), "heading_error_max_rad": _max_abs(heading),
        "lateral_error_rms_m": _rms(lateral), "lateral_error_max_m": _max_abs(lateral),
        "nees_mean": float(np.mean(eps)) if finite.all() else None,
        "nees_inside_fraction": float(np.mean((eps > lo) & (eps < hi)))
        if finite.all() else None,
    }


def gain_norm_per_lap(tr: Trace, lap_length: float) -> list[float] | None:
    """‖ΔK‖, the adapted state gain's deviation from its design, at the end of each lap
    of a closed track (the last entry: where the run ended), for a controller recording
    ``delta_K`` (EMRAC); None otherwise. Its growth lap after lap is parameter drift."""
    if "delta_K" not in tr.shapes or not tr.ticks:
        return None
    norm = np.linalg.norm(tr["ctrl_delta_K"].reshape(tr.ticks, -1), axis=1)
    lap = np.floor(tr["s"] / lap_length).astype(int)
    ends = list(np.flatnonzero(np.diff(lap) > 0))  # each lap's last tick
    if not ends or ends[-1] != tr.ticks - 2:  # a run that ended within a lap: its end
        ends.append(tr.ticks - 1)
    return [float(norm[i]) for i in ends]


def gain_per_lap(tr: Trace, lap_length: float, laps: int) -> list[list[float]] | None:
    """ΔK̄, the adapted state gain's deviation from its design averaged over each lap a
    run completed (at most ``laps``; a lap it ended in is left out), for a controller
    recording ``delta_K`` (EMRAC); None otherwise. ``noise_share_per_lap`` compares two
    runs' (noisy and ideal sensors) to take out what the noise did to the gains."""
    if "delta_K" not in tr.shapes or not tr.ticks:
        return None
    gains = tr["ctrl_delta_K"].reshape(tr.ticks, -1)
    lap = np.floor(tr["s"] / lap_length).astype(int)
    done = min(laps, int(tr["s"][-1] // lap_length))
    return [gains[lap == i].mean(axis=0).tolist() for i in range(done)]


def noise_share_per_lap(noisy: list[list[float]], ideal: list[list[float]]) -> list[float]:
    """‖ΔK̄noisy − ΔK̄ideal‖ of each lap both runs completed: the part of the adapted state
    gain the measurement noise put there, the same controller's gain on ideal sensors
    (its adaptation to the tyres and the road, which converges on its own without σ)
    taken out. Its growth lap after lap is parameter drift."""
    return [float(np.linalg.norm(np.subtract(a, b)))
            for a, b in zip(noisy, ideal, strict=False)]


def compute_metrics(result: RunResult) -> dict:
    """The metrics object of ``run --metrics``: its documented keys, the controller's
    (``CONTROLLER_METRICS``) as its ``run_metrics`` gives them, then any of its own."""
    tr = result.trace
    exp = result.experiment
    period = exp.settings.simulation.control_period
    steer = tr["steer_applied"]
    steer_rate = np.diff(steer) / period if len(steer) > 1 else np.zeros(0)
    own = controller_metrics(exp.controller, {name: tr[f"ctrl_{name}"] for name in tr.shapes},
                             {name: tr[name] for name in SCALARS})
    wall = result.wall_time
    # ay from qacc is the last physics step's: one-step spikes (a wheel landing, a
    # let-go) are not what the car sustains, so the maximum is of a 0.1 s average.
    window = max(1, int(round(ACCEL_WINDOW / period)))
    failed = result.status in FAILURES
    columns = tr.columns() if tr.tyres is not None else {}
    slip_max = _max_abs(columns["tyre_alpha"]) if columns else None
    load_min = float(columns["tyre_fz"].min()) if columns and tr.ticks else None
    return {
        "scenario": exp.scenario.name,
        "track": exp.track.name,
        "controller": exp.controller_name,
        "status": result.status,
        "sim_time_s": result.sim_time,
        "wall_time_s": wall,
        "real_time_factor": result.sim_time / wall if wall > 0 else math.inf,
        "distance_m": result.distance,
        "ticks": tr.ticks,
        "cross_track_rms_m": _rms(tr["cross_track_error"]),
        "cross_track_max_m": _max_abs(tr["cross_track_error"]),
        "lateral_error_max_m": own["lateral_error_max_m"],
        "model_error_rms": own["model_error_rms"],
        "heading_error_rms_rad": _rms(tr["heading_error"]),
        "steer_max_rad": _max_abs(steer),
        "steer_rate_rms_rad_s": _rms(steer_rate),
        "lateral_accel_max_mps2": _max_abs(_moving_average(tr["lateral_accel"], window)),
        "speed_error_rms_mps": _rms(tr["vx"] - tr["speed_des"]),
        "switching_norm_max": own["switching_norm_max"],
        "slip_angle_max_rad": slip_max,
        "wheel_load_min_n": load_min,
        "gains_within_bounds": own["gains_within_bounds"],
        "failure_time_s": result.sim_time if failed else None,
        "failure_distance_m": result.distance if failed else None,
        "estimation": estimation_metrics(tr),
        "gain_norm_per_lap": gain_norm_per_lap(tr, exp.track.length)
        if exp.track.closed and exp.laps > 1 else None,
        "gain_per_lap": gain_per_lap(tr, exp.track.length, exp.laps)
        if exp.track.closed and exp.laps > 1 else None,
        "trace_sha256": tr.sha256(),
        **{key: value for key, value in own.items() if key not in CONTROLLER_METRICS},
    }


# The summary table the commands print: (metric, heading, format).
SUMMARY_COLUMNS = (("scenario", "scenario", "{}"), ("track", "track", "{}"),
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
