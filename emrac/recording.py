"""What EMRAC shows of a run: its recording layout (plain data, which ``viz`` turns into
Rerun entities and tabs) and its run metrics, read from the signals it records
(``Emrac.record_shapes``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .interface import CONTROLLER_METRICS, Line, Plot, RecordLayout, Tab

RED, BLUE, ORANGE = (214, 39, 40), (31, 119, 180), (255, 127, 14)
GREEN, GREY, PURPLE = (44, 160, 44), (127, 127, 127), (148, 103, 189)
# The states x = [vy, rz, ηe, Δψ, δa]: entity name and label (the first n of a model).
STATES = (("vy", "lateral velocity vy (m/s)"), ("rz", "yaw rate rz (rad/s)"),
          ("eta_e", "lateral error ηe (m)"), ("dpsi", "heading error Δψ (rad)"),
          ("delta", "actuator state δa (rad)"))
GAIN_COLOURS = (RED, BLUE, GREEN, ORANGE, PURPLE)
GAINS = ("emrac/gains/state", "emrac/gains/reference", "emrac/gains/switching",
         "emrac/gains/linear_weight")


def layout(n: int) -> RecordLayout:
    """An n-state EMRAC's plots: each state against the reference model (red the model,
    blue the car, orange their error), the adapted gains, ‖φN‖, and the linear share ρ
    with the adaptation weight w; tabs as in the thesis's figures 5.6 and 5.8."""
    states = tuple(Plot(f"emrac/states/{key}", label, (
        Line("xm", f"{label}: reference model", RED, element=i),
        Line("x", f"{label}: vehicle", BLUE, element=i),
        Line("xe", f"{label}: error", ORANGE, element=i)))
        for i, (key, label) in enumerate(STATES[:n]))
    plots = (*states,
             Plot(GAINS[0], "State gains K", tuple(
                 Line("K", f"K[{key}]", GAIN_COLOURS[i], element=i)
                 for i, (key, _) in enumerate(STATES[:n]))),
             Plot(GAINS[1], "Reference gain KR", (Line("KR", "KR (rad·m)", BLUE),)),
             Plot(GAINS[2], "Switching gain KN", (Line("KN", "KN (rad)", PURPLE),)),
             Plot("emrac/switching", "‖φN‖",
                  (Line("phi", "‖φN‖ (rad)", PURPLE, magnitude=True),)),
             Plot(GAINS[3], "Linear share ρ and weight w", (
                 Line("linear_share", "ρ: share of the model's ay delivered", GREY),
                 Line("linear_weight", "w: adaptation weight", GREEN))))
    tabs = (Tab("States vs reference model", tuple(p.path for p in states), first=True),
            Tab("Steering and ‖φN‖", ("emrac/switching",), joins="steering"),
            Tab("Adaptive gains", GAINS))
    return RecordLayout(plots, tabs)


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if len(a) else 0.0


def _max_abs(a: np.ndarray) -> float:
    return float(np.max(np.abs(a))) if len(a) else 0.0


def metrics(signals: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """ηe max, each state's model-following error (RMS) and ‖φN‖ max, from a run's
    signals (the bounds check is the controller's: it needs its lattice)."""
    xe = signals["xe"]
    model_error = dict(CONTROLLER_METRICS["model_error_rms"])
    model_error.update({key: _rms(xe[:, i]) for i, (key, _) in enumerate(STATES[:xe.shape[1]])})
    return {"lateral_error_max_m": _max_abs(signals["x"][:, 2]),
            "model_error_rms": model_error,
            "switching_norm_max": _max_abs(signals["phi"])}
