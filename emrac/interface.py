"""The controller interface that EMRAC and the baseline controllers share.

A simulator (or a test's linear plant) fills a ``Measurement`` each control tick and calls
``step``; the controller returns the road-wheel angle command. ``record`` lists the
per-tick values a user wants to plot, as fixed-size arrays or floats; ``record_row`` holds
the same values packed flat in ``record_shapes`` order (``record_slices`` says where), so
a runner collects a columnar trace one row per tick.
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
    ``path_curvature`` κdes at the car.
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
    """A lateral controller: ``reset`` then ``step`` once per control period."""

    name: str
    period: float
    record_row: Sequence[float]
    needs_front_axle: bool  # whether the runner must measure ``front_axle_offset``

    def reset(self) -> None: ...

    def step(self, m: Measurement) -> float:
        """The road-wheel angle command δf,des (rad) for the next period."""
        ...

    def record_shapes(self) -> dict[str, tuple[int, ...]]:
        """Names and shapes of the values ``record`` returns (``()`` for a float)."""
        ...

    def record(self) -> dict:
        """This tick's inspectable values (arrays are views: copy before the next step)."""
        ...
