"""The centreline: arc length s, position, heading ψ and curvature κ at a fixed spacing."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def wrap_angle(angle: float) -> float:
    """Wrap an angle to [−π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, eq=False)
class Centreline:
    """A desired path sampled at a fixed spacing.

    Arrays have one entry per sample; ``s[0] = 0``. A closed loop does not repeat its first
    sample: the segment from the last sample back to the first closes it, and ``length``
    includes that segment. Widths are the road's half widths (m) to each side.
    """

    name: str
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    width_left: np.ndarray
    width_right: np.ndarray
    verge: float
    closed: bool
    length: float
    elevation: np.ndarray | None = None  # z(s) (m), where the source has it (OpenDRIVE)
    bank: np.ndarray | None = None  # the road's bank angle (rad, + falling to the right)
    _lists: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("s", "x", "y", "heading", "curvature", "width_left", "width_right",
                     "elevation", "bank"):
            if getattr(self, name) is None:
                continue
            arr = np.ascontiguousarray(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        # Plain lists: the per-tick projection walks a few samples in pure Python, where
        # list indexing is several times cheaper than numpy scalar access.
        object.__setattr__(
            self,
            "_lists",
            (self.x.tolist(), self.y.tolist(), self.heading.tolist(), self.curvature.tolist()),
        )

    @property
    def has_heights(self) -> bool:
        """Whether the road has elevation or banking (it is then a 3D surface)."""
        z = 0.0 if self.elevation is None else float(np.ptp(self.elevation))
        bank = 0.0 if self.bank is None else float(np.max(np.abs(self.bank)))
        return z > 0.01 or bank > 1e-3

    @property
    def size(self) -> int:
        return len(self.s)

    @property
    def spacing(self) -> float:
        return self.length / (self.size if self.closed else self.size - 1)

    @property
    def half_width(self) -> float:
        """The narrowest half width of the road (m)."""
        return float(min(self.width_left.min(), self.width_right.min()))

    def wrap_s(self, s: float | np.ndarray) -> float | np.ndarray:
        """Map s into [0, length) for a closed loop; clamp it for an open track."""
        if self.closed:
            return np.mod(s, self.length)
        return np.clip(s, 0.0, self.length)

    def _interp(self, values: np.ndarray, s: float | np.ndarray) -> np.ndarray:
        s = self.wrap_s(np.asarray(s, dtype=float))
        if self.closed:
            knots = np.append(self.s, self.length)
            values = np.append(values, values[0])
            return np.interp(s, knots, values)
        return np.interp(s, self.s, values)

    def sampler(self, values: np.ndarray):
        """A function s ↦ ``values`` (one per sample) linearly interpolated, for one float
        at a time: plain-float arithmetic, several times cheaper per call than np.interp,
        for the control loop. It wraps on a closed loop and holds the ends of an open one."""
        v, n, ds = list(map(float, values)), self.size, self.spacing
        last = n - 1

        def around(s: float) -> float:  # a closed loop
            f = s / ds
            i = int(f)
            fraction = f - i
            i %= n
            j = i + 1 if i < last else 0
            return v[i] + (v[j] - v[i]) * fraction

        def along(s: float) -> float:  # an open track
            f = s / ds
            i = int(f)
            if i >= last:
                return v[-1]
            fraction = f - i
            if i < 0:
                i = 0
            return v[i] + (v[i + 1] - v[i]) * fraction

        return around if self.closed else along

    def curvature_at(self, s: float | np.ndarray) -> np.ndarray:
        return self._interp(self.curvature, s)

    def position_at(self, s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._interp(self.x, s), self._interp(self.y, s)

    def heading_at(self, s: float | np.ndarray) -> np.ndarray:
        unwrapped = np.unwrap(self.heading)
        if self.closed:
            # Continue the heading over the closing segment without a 2π jump.
            turn = wrap_angle(self.heading[0] - self.heading[-1])
            s = self.wrap_s(np.asarray(s, dtype=float))
            knots = np.append(self.s, self.length)
            values = np.append(unwrapped, unwrapped[-1] + turn)
            return np.interp(s, knots, values)
        return np.interp(self.wrap_s(np.asarray(s, dtype=float)), self.s, unwrapped)

    def normals(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit normals to the left of the path."""
        return -np.sin(self.heading), np.cos(self.heading)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return float(self.x.min()), float(self.x.max()), float(self.y.min()), float(self.y.max())
