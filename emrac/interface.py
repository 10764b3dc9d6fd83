"""The controller protocol: what EMRAC, the baselines and a user's own controller share.

A controller is any object with

- ``reset()``: called once before each run;
- ``step(measurement) -> float``: called once per control period (``settings``'
  ``simulation.control_period``, 10 ms by default) with a ``Measurement``; it returns the
  front road-wheel angle command δf,des (rad). The plant's steering actuator then delays
  and lags it; the plant saturates nothing, so a controller keeps its own limits.

and, optionally,

- ``record_shapes() -> dict[str, tuple]`` and ``record_row``: signals of its own to keep
  in the trace (as ``ctrl_<name>``) and the recording. ``record_shapes`` names each
  signal and its shape (``()`` for a float, ``(n,)`` for an array); ``record_row`` is
  read right after each ``step`` and holds the values packed flat in that order
  (``record_slices`` says where each sits), so a runner collects a columnar trace one row
  per tick without copying;
- ``record_units() -> dict[str, str]``: their units, for the trace table's schema and the
  recording's labels;
- ``record_layout() -> RecordLayout``: how the recording shows them, as plain data
  (entity paths, signal names, labels, colours; this module's ``Line``, ``Plot`` and
  ``Tab``): its plots (one entity each) and the tabs that show them; a tab may join one
  of the runner's (``STANDARD_TABS``: EMRAC's ‖φN‖ joins the steering) or come first.
  Without one, each signal is an entity ``controller/<name>/<signal>`` and the signals
  share a tab;
- ``run_metrics(signals, trace) -> dict``: its metrics of a run, from its signals (arrays
  by name, one row per tick) and the trace's columns by name (``vx``, ``time``, …): values
  for the metrics' controller keys (``CONTROLLER_METRICS``) or keys of its own;
- ``name``: how tables, folders and recordings call it (default: the class's name);
- ``needs_front_axle``: False when it never reads ``front_axle_offset`` (one projection a
  tick less).

A controller that raises, or returns something other than a finite number, ends the run
with the status ``controller_error``. The simulator (``sim``) builds one from
``[controller_options]`` and a spec such as ``my_package.module:Class``; see
``sim.experiment.controllers``.

A minimal controller, steering to the path's curvature plus a heading correction::

    class Heading:
        def __init__(self, gain=0.5, wheelbase=2.8):
            self.gain, self.wheelbase = gain, wheelbase

        def reset(self):
            pass

        def step(self, m):
            return self.wheelbase * m.path_curvature - self.gain * m.heading_error

and one that records its heading term, plots it beside the command in a tab of its own
and reports its largest value::

    class RecordedHeading(Heading):
        def reset(self):
            self.record_row = [0.0, 0.0]

        def record_shapes(self):
            return {"u": (), "heading_term": ()}

        def record_units(self):
            return {"u": "rad", "heading_term": "rad"}

        def record_layout(self):
            return RecordLayout(
                plots=(Plot("heading/terms", "Command and heading term", (
                    Line("u", "δf command (rad)", (31, 119, 180)),
                    Line("heading_term", "−k·Δψ (rad)", (255, 127, 14)))),),
                tabs=(Tab("Heading law", ("heading/terms",)),))

        def run_metrics(self, signals, trace):
            return {"heading_term_max_rad": float(abs(signals["heading_term"]).max())}

        def step(self, m):
            term = -self.gain * m.heading_error
            u = self.wheelbase * m.path_curvature + term
            self.record_row = [u, term]
            return u
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

Colour = tuple[int, int, int]  # sRGB, 0–255
# The metrics a controller may fill (``run_metrics``), and their values when it does not:
# what a run reports for a controller without a reference model, switching or bounds.
CONTROLLER_METRICS: dict[str, Any] = {
    "lateral_error_max_m": 0.0,
    "model_error_rms": {"vy": 0.0, "rz": 0.0, "eta_e": 0.0, "dpsi": 0.0, "delta": 0.0},
    "switching_norm_max": 0.0,
    "gains_within_bounds": True,
}


@dataclass(frozen=True)
class Line:
    """One line of a plot: the recorded ``signal`` (its ``element`` for an array signal),
    or its magnitude (``magnitude``), with its legend ``label`` and ``colour``."""

    signal: str
    label: str
    colour: Colour
    element: int | None = None
    magnitude: bool = False


@dataclass(frozen=True)
class Plot:
    """One time-series entity of the recording, at ``path`` (under the run's own,
    e.g. ``emrac/states/vy``), and its view's ``title``."""

    path: str
    title: str
    lines: tuple[Line, ...]


@dataclass(frozen=True)
class Tab:
    """A tab of the recording's layout showing these plots (entity paths), in a grid or
    (``grid`` False) one above the other. ``joins`` names a tab of the runner's
    (``STANDARD_TABS``) that this one takes the place of, its views first; ``first`` puts
    it before the runner's tabs."""

    name: str
    plots: tuple[str, ...]
    grid: bool = True
    joins: str | None = None
    first: bool = False


STANDARD_TABS = ("curvature", "steering", "tracking")  # the runner's tabs a Tab may join


@dataclass(frozen=True)
class RecordLayout:
    """How a recording shows a controller's signals: its plots and the tabs that show
    them."""

    plots: tuple[Plot, ...]
    tabs: tuple[Tab, ...] = ()

    def __post_init__(self) -> None:
        for tab in self.tabs:
            if tab.joins is not None and tab.joins not in STANDARD_TABS:
                raise ValueError(f"tab {tab.name!r} joins {tab.joins!r}, not one of "
                                 f"{', '.join(STANDARD_TABS)}")


@dataclass(slots=True)
class Measurement:
    """What a lateral controller may use at one tick (SI units, ISO 8855 signs).

    ``vx``, ``vy`` body-frame velocity at the CG; ``yaw_rate`` rz; ``steering`` the applied
    front road-wheel angle δf; ``reference_curvature`` κref from the planner;
    ``lookahead_offset`` ηe,la (path offset at the look-ahead point, positive when the path
    is to the left) and ``lookahead_distance`` dla from the rear axle;
    ``front_axle_offset`` the path's offset from the front axle centre along the car's
    lateral axis; ``heading_error`` the car's heading minus the path's (rad);
    ``path_curvature`` κdes at the car; ``cross_track_error`` ηxt, the path's offset from
    the CG along the car's lateral axis (m, positive when the path is to the left).
    """

    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    steering: float = 0.0
    reference_curvature: float = 0.0
    lookahead_offset: float = 0.0
    lookahead_distance: float = 1.0
    front_axle_offset: float = 0.0
    heading_error: float = 0.0
    path_curvature: float = 0.0
    cross_track_error: float = 0.0


def record_slices(shapes: dict[str, tuple[int, ...]]) -> dict[str, slice]:
    """Where each named value sits in a flat record row (``record_shapes`` order)."""
    out, start = {}, 0
    for name, shape in shapes.items():
        size = math.prod(shape)
        out[name] = slice(start, start + size)
        start += size
    return out


def record_width(shapes: dict[str, tuple[int, ...]]) -> int:
    return sum(math.prod(shape) for shape in shapes.values())


class Controller(Protocol):
    """The required part of the protocol: ``reset`` then ``step`` once per control
    period."""

    def reset(self) -> None: ...

    def step(self, m: Measurement) -> float:
        """The road-wheel angle command δf,des (rad) for the next period."""
        ...


class RecordingController(Controller, Protocol):
    """A controller with signals of its own (the optional part of the protocol): the
    built-in controllers are these."""

    name: str
    record_row: Sequence[float]
    needs_front_axle: bool  # whether the runner must measure ``front_axle_offset``

    def record_shapes(self) -> dict[str, tuple[int, ...]]:
        """Names and shapes of the recorded values (``()`` for a float)."""
        ...


def declared_layout(controller: object) -> RecordLayout | None:
    """The controller's ``record_layout()``, or None when it declares none."""
    declare = getattr(controller, "record_layout", None)
    return declare() if callable(declare) else None


def check_layout(layout: RecordLayout, shapes: dict[str, tuple[int, ...]]) -> None:
    """Raise ValueError where the layout shows a signal the controller does not record
    (``record_shapes``), or an array signal without one of its elements."""
    for plot in layout.plots:
        for line in plot.lines:
            shape = shapes.get(line.signal)
            if shape is None:
                raise ValueError(f"plot {plot.path!r} shows {line.signal!r}, which the "
                                 f"controller does not record (it records: "
                                 f"{', '.join(shapes) or 'nothing'})")
            if shape and (line.element is None or not 0 <= line.element < shape[0]):
                raise ValueError(f"plot {plot.path!r} shows the array {line.signal!r} "
                                 f"(shape {shape}): give an element in 0…{shape[0] - 1}")
            if not shape and line.element is not None:
                raise ValueError(f"plot {plot.path!r} shows an element of {line.signal!r}, "
                                 "a float")


def declared_units(controller: object) -> dict[str, str]:
    """The controller's ``record_units()``, or none."""
    declare = getattr(controller, "record_units", None)
    return dict(declare()) if callable(declare) else {}


def controller_metrics(controller: object, signals: Mapping[str, np.ndarray],
                trace: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """``CONTROLLER_METRICS`` updated with the controller's ``run_metrics`` of a run
    (which a run without a tick does not ask for)."""
    out = {key: dict(value) if isinstance(value, dict) else value
           for key, value in CONTROLLER_METRICS.items()}
    measure = getattr(controller, "run_metrics", None)
    if callable(measure) and len(trace.get("time", ())):
        out.update(measure(signals, trace))
    return out
