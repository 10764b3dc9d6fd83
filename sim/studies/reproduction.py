"""The claims of the thesis's §5.4 (the Gaydon experiment), measured on a run's trace.

Each claim is judged from the saved trace (flat columns, as ``trace.parquet`` holds them),
per corner where the claim is per corner. A corner is a stretch where the desired path's
curvature |κdes| ≥ ``CORNER_CURVATURE`` for at least ``CORNER_MIN_TIME``; its entry and exit
are its first and last thirds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CORNER_CURVATURE = 0.002  # 1/m: a radius of 500 m or less
CORNER_MIN_TIME = 1.0  # s
ETA_E_LIMIT = 0.1  # m: "ηe stays below 0.1 m"
SWITCHING_LIMIT = 0.02  # rad: "‖φN‖ stays ≤ 0.02"
SMOOTH_FREQUENCY = 2.0  # Hz: steering content above this counts as high-frequency
SMOOTH_SHARE = 0.01  # "smooth": under 1 % of δf's variance above SMOOTH_FREQUENCY
IDENTICAL_SHARE = 0.05  # "virtually identical": differences within 5 % of the peak


@dataclass(frozen=True)
class Corner:
    """Ticks ``start``–``stop`` (a slice), the sign of its curvature (+1 left, −1 right)
    and its peak |κdes| (1/m)."""

    start: int
    stop: int
    direction: int
    peak_curvature: float

    @property
    def ticks(self) -> slice:
        return slice(self.start, self.stop)

    def thirds(self) -> tuple[slice, slice]:
        third = max(1, (self.stop - self.start) // 3)
        return slice(self.start, self.start + third), slice(self.stop - third, self.stop)


@dataclass(frozen=True)
class Claim:
    """One claim of the thesis, what the run shows (``measured``, in words and figures)
    and whether it holds; ``holds`` is None where the run cannot say (no EMRAC states, or
    fewer than the three actuator cases). ``decides`` says what decides it, measured by
    the claims' experiments (empty until ``sim.studies.claims.explain`` fills it)."""

    claim: str
    measured: str
    holds: bool | None
    decides: str = ""  # what decides it, from the claims' experiments (sim.studies.claims)

    @property
    def mark(self) -> str:
        return {True: "holds", False: "does not hold", None: "not measured"}[self.holds]


def corners(columns: dict[str, np.ndarray], period: float) -> list[Corner]:
    kappa = np.asarray(columns["kappa_des"])
    on = np.abs(kappa) >= CORNER_CURVATURE
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
    out = []
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if (stop - start) * period < CORNER_MIN_TIME:
            continue
        k = kappa[start:stop]
        peak = int(np.argmax(np.abs(k)))
        out.append(Corner(int(start), int(stop), 1 if k[peak] > 0 else -1,
                          float(abs(k[peak]))))
    return out


def _max_abs(a: np.ndarray) -> float:
    return float(np.max(np.abs(a))) if len(a) else 0.0


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if len(a) else 0.0


def _sequence(values: list[float], digits: int = 4) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in values)


def high_frequency_share(signal: np.ndarray, period: float,
                         cutoff: float = SMOOTH_FREQUENCY) -> float:
    """The share of a signal's variance above ``cutoff`` (Hz): its spectrum's energy
    there over all of it, after removing the mean (0 for a constant signal)."""
    x = np.asarray(signal, dtype=float)
    x = x - x.mean()
    power = np.abs(np.fft.rfft(x)) ** 2
    power[0] = 0.0
    total = power.sum()
    if total == 0:
        return 0.0
    frequency = np.fft.rfftfreq(len(x), period)
    return float(power[frequency > cutoff].sum() / total)


def claims(columns: dict[str, np.ndarray], period: float,
           cases: dict[str, dict[str, np.ndarray]] | None = None) -> list[Claim]:
    """The §5.4 claims on one run (``columns``); ``cases`` (scenario name → columns) are
    the three actuator cases for the robustness claim."""
    found = corners(columns, period)
    emrac = "ctrl_x_2" in columns and "ctrl_xe_2" in columns
    out: list[Claim] = []
    if emrac and found:
        eta = np.asarray(columns["ctrl_x_2"])
        peaks = [_max_abs(eta[c.ticks]) for c in found]
        below = _max_abs(eta) < ETA_E_LIMIT
        falling = all(b <= a for a, b in zip(peaks, peaks[1:], strict=False))
        out.append(Claim("ηe stays below 0.1 m", f"max |ηe| {_max_abs(eta):.4f} m", below))
        out.append(Claim("its peak falls corner to corner",
                         f"per corner {_sequence(peaks)} m", falling))
        error = np.asarray(columns["ctrl_xe_2"])
        errors = [_rms(error[c.ticks]) for c in found]
        first_largest = errors[0] == max(errors) and errors[-1] < errors[0]
        out.append(Claim("the model errors are largest in the first corner, then shrink",
                         f"ηe − ηe,m RMS per corner {_sequence(errors, 5)} m",
                         first_largest))
    else:
        why = "no EMRAC states in this run" if not emrac else "no corner on this track"
        for text in ("ηe stays below 0.1 m", "its peak falls corner to corner",
                     "the model errors are largest in the first corner, then shrink"):
            out.append(Claim(text, why, None))
    if "ctrl_phi" in columns:
        phi = _max_abs(columns["ctrl_phi"])
        out.append(Claim("‖φN‖ stays ≤ 0.02", f"max ‖φN‖ {phi:.4f} rad",
                         phi <= SWITCHING_LIMIT))
    else:
        out.append(Claim("‖φN‖ stays ≤ 0.02", "no switching action in this run", None))
    steer = np.asarray(columns["steer_applied"])
    after = found[0].stop if found else 0
    share = high_frequency_share(steer[after:], period)
    out.append(Claim("δf is smooth after the first corner",
                     f"{100 * share:.3f} % of δf's variance above {SMOOTH_FREQUENCY:g} Hz",
                     share < SMOOTH_SHARE))
    out.append(_robustness(cases))
    right = [c for c in found if c.direction < 0]
    xt = np.asarray(columns["cross_track_error"])
    signs = []
    for c in right:
        entry, leave = c.thirds()
        signs.append((float(np.mean(xt[entry])), float(np.mean(xt[leave]))))
    cut = bool(right) and all(a > 0 > b for a, b in signs)
    out.append(Claim("the look-ahead cuts corners: ηxt > 0 entering a right-hand corner, "
                     "< 0 leaving it",
                     "mean ηxt entry / exit per right-hand corner: " +
                     "; ".join(f"{a:+.3f} / {b:+.3f} m" for a, b in signs)
                     if right else "no right-hand corner", cut if right else None))
    return out


ROBUSTNESS_CASES = ("gaydon-no-actuator", "gaydon", "gaydon-slow-actuator")


def _robustness(cases: dict[str, dict[str, np.ndarray]] | None) -> Claim:
    text = "the three actuator cases give virtually identical ηxt and δf"
    if not cases or not all(name in cases for name in ROBUSTNESS_CASES):
        return Claim(text, "needs the runs of " + ", ".join(ROBUSTNESS_CASES), None)
    nominal = cases["gaydon"]
    worst = {"steer_applied": 0.0, "cross_track_error": 0.0}
    for name in ROBUSTNESS_CASES:
        if name == "gaydon":
            continue
        for key in worst:
            a, b = np.asarray(nominal[key]), np.asarray(cases[name][key])
            n = min(len(a), len(b))
            worst[key] = max(worst[key], _max_abs(a[:n] - b[:n]))
    share = {key: worst[key] / max(_max_abs(nominal[key]), 1e-12) for key in worst}
    holds = all(value <= IDENTICAL_SHARE for value in share.values())
    return Claim(text, f"largest difference from the nominal run: δf "
                       f"{worst['steer_applied']:.5f} rad "
                       f"({100 * share['steer_applied']:.1f} % of its peak), ηxt "
                       f"{worst['cross_track_error']:.4f} m "
                       f"({100 * share['cross_track_error']:.1f} %)", holds)


# -- the figures the claims' experiments compare (sim.studies.claims) ----------------------

def eta_peaks(columns: dict[str, np.ndarray], period: float) -> list[float]:
    """max |ηe| in each corner (m); empty without EMRAC states."""
    if "ctrl_x_2" not in columns:
        return []
    eta = np.asarray(columns["ctrl_x_2"])
    return [_max_abs(eta[c.ticks]) for c in corners(columns, period)]


def falls(values: list[float]) -> bool:
    """Whether a per-corner sequence falls (never rises) corner to corner."""
    return bool(values) and all(b <= a for a, b in zip(values, values[1:], strict=False))


def peak_ratios(adaptive: dict[str, np.ndarray], fixed: dict[str, np.ndarray],
                period: float) -> list[float]:
    """Per corner, the adaptive run's ηe peak over the fixed-gain run's on the same plant
    and path: each corner's severity (its curvature, speed and the plant's answer to
    them) is in both and cancels, so what is left is what adaptation did. Empty when
    either run lacks EMRAC states or they do not pass the same corners."""
    a, b = eta_peaks(adaptive, period), eta_peaks(fixed, period)
    if not a or len(a) != len(b):
        return []
    return [x / y if y > 0 else float("nan") for x, y in zip(a, b, strict=True)]


def model_error_rms(columns: dict[str, np.ndarray], period: float) -> list[float]:
    """RMS of ηe − ηe,m in each corner (m); empty without the reference model."""
    if "ctrl_xe_2" not in columns:
        return []
    error = np.asarray(columns["ctrl_xe_2"])
    return [_rms(error[c.ticks]) for c in corners(columns, period)]


def right_corner_sides(columns: dict[str, np.ndarray], period: float
                       ) -> list[tuple[float, float]]:
    """Mean ηxt (m) over the entry and the exit third of each right-hand corner: > 0 at
    the entry and < 0 at the exit is cutting it, both < 0 running wide."""
    xt = np.asarray(columns["cross_track_error"])
    out = []
    for c in corners(columns, period):
        if c.direction < 0:
            entry, leave = c.thirds()
            out.append((float(np.mean(xt[entry])), float(np.mean(xt[leave]))))
    return out


def cuts_corners(sides: list[tuple[float, float]]) -> bool:
    return bool(sides) and all(a > 0 > b for a, b in sides)


def middle_half(c: Corner) -> slice:
    quarter = (c.stop - c.start) // 4
    return slice(c.start + quarter, c.stop - quarter)


def rear_slip_lead(columns: dict[str, np.ndarray], period: float, lr: float,
                   lookahead_distance) -> list[tuple[float, float]]:
    """Per corner, over its middle half: the mean of |αr|·dla, how far the rear slip
    angle αr = atan((vy − lr·rz)/vx) turns a look-ahead point on the body axis inside the
    path point the rear axle's arc needs (m), and the mean |ηxt| (m). ``lookahead_distance``
    maps vx (an array, m/s) to dla (m): the run's planner."""
    vx = np.asarray(columns["vx"])
    slip = np.arctan((np.asarray(columns["vy"]) - lr * np.asarray(columns["yaw_rate"])) /
                     np.maximum(np.abs(vx), 1e-9))
    lead = np.abs(slip) * lookahead_distance(vx)
    xt = np.abs(np.asarray(columns["cross_track_error"]))
    return [(float(np.mean(lead[middle_half(c)])), float(np.mean(xt[middle_half(c)])))
            for c in corners(columns, period)]
