"""The controller protocol: what EMRAC, the baselines and a user's own controller share.

A controller is any object with

- ``reset()``: called once before each run;
- ``step(measurement) -> float``: called once per control period (``settings``'
  ``simulation.control_period``, 10 ms by default) with a ``Measurement``; it returns the
  front road-wheel angle command δf,des (rad). The plant's steering actuator then delays
  and lags it; the plant saturates nothing, so a controller keeps its own limits.

and, optionally,

- ``record_shapes() -> dict[str, tuple]`` and ``record_row``: signals of its own to keep
  in the trace and the recording (under ``controller/<name>/``). ``record_shapes`` names
  each signal and its shape (``()`` for a float, ``(n,)`` for an array); ``record_row`` is
  read right after each ``step`` and holds the values packed flat in that order
  (``record_slices`` says where each sits), so a runner collects a columnar trace one row
  per tick without copying;
- ``record_units() -> dict[str, str]``: their units, for the trace table's schema;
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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol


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
