"""Projection of a pose onto the centreline, and lateral offsets of the path along a line.

Both queries walk the polyline from a hint (the previous tick's sample index) instead of
searching globally: that keeps them fast (a few segments a tick) and unambiguous where
distant parts of a track come close. The walks are compiled (``_projection.c``: the
closed loop runs three a tick). Each walk steps chord by chord until the chord's span
holds the foot (projection) or the crossing (offset along a line), at most 400 chords
from the hint; past that this module starts again from a global search.

The projection's chord foot is refined by one Newton step onto the normal of the smooth
curve, whose heading turns linearly along the chord; offsets on each chord are corrected
by the chord's sagitta κ h² t(1 − t)/2, so that the sampled polyline reproduces the
smooth curve to well under a millimetre.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .centreline import Centreline

try:
    from ._projection import Walker
except ImportError as exc:  # a source tree that was never installed
    raise ImportError("tracks._projection is not built: install the project "
                      "(pip install -e .)") from exc


class Projection(NamedTuple):
    """The foot of a point on the centreline.

    ``s`` arc length (m, unwrapped for a closed loop within one lap: [0, length));
    ``lateral_offset`` the point's signed distance from the path, positive to the path's
    left (Frenet d); ``heading_error`` the pose's heading minus the path's (rad);
    ``index`` the sample that starts the chord, the hint for the next query.
    """

    s: float
    lateral_offset: float
    heading_error: float
    index: int


class TrackProjector:
    """Local projection onto one centreline."""

    def __init__(self, centreline: Centreline):
        self.track = centreline
        self._n = centreline.size
        self._closed = centreline.closed
        x, y, heading, kappa = centreline._lists
        walker = Walker(x, y, heading, kappa, centreline.s.tolist(), centreline.closed,
                        centreline.length)
        # The compiled walks from a hint, for callers that handle their None (no foot or
        # crossing near the hint) with ``project_far`` / ``offset_far``: the closed loop.
        # project_near(x, y, heading, hint) -> (s, offset, heading_error, index) | None;
        # offset_near(x, y, heading, hint) -> (offset, index) | None.
        self.project_near = walker.project
        self.offset_near = walker.offset_along

    # -- helpers ------------------------------------------------------------------------
    def _clamp(self, i: int) -> int:
        if self._closed:
            return i % self._n
        return 0 if i < 0 else (self._n - 2 if i > self._n - 2 else i)

    def nearest_index(self, x: float, y: float, heading: float | None = None) -> int:
        """Global search for the sample nearest a point (used once, to start a walk).

        With a heading, samples whose path heading differs by more than 90° are skipped,
        which picks the right branch where a track crosses or nearly touches itself.
        """
        d2 = (self.track.x - x) ** 2 + (self.track.y - y) ** 2
        if heading is not None:
            dpsi = np.abs((self.track.heading - heading + np.pi) % (2 * np.pi) - np.pi)
            d2 = np.where(dpsi < np.pi / 2, d2, np.inf)
            if not np.isfinite(d2).any():
                d2 = (self.track.x - x) ** 2 + (self.track.y - y) ** 2
        return self._clamp(int(np.argmin(d2)))

    # -- queries ------------------------------------------------------------------------
    def project(self, x: float, y: float, heading: float = 0.0, hint: int | None = None
                ) -> Projection:
        """Project the point (x, y) with ``heading`` onto the path, walking from ``hint``
        (without one, from the nearest sample whose heading is within 90°)."""
        i = self.nearest_index(x, y, heading) if hint is None else hint
        p = self.project_near(x, y, heading, i) or self.project_far(x, y, heading)
        # Built in C: the NamedTuple's own __new__ is Python code (0.1 µs against 0.23).
        return tuple.__new__(Projection, p)

    def project_far(self, x: float, y: float, heading: float) -> tuple:
        """The projection when the walk from the hint found no foot (a jump or a spin):
        a walk from the nearest sample of all, as ``project_near``'s tuple."""
        p = self.project_near(x, y, heading, self.nearest_index(x, y))
        if p is None:  # pragma: no cover - a global start is at most a step away
            raise RuntimeError("projection walk did not converge")
        return p

    def lateral_offset_along(self, x: float, y: float, heading: float, hint: int
                             ) -> tuple[float, int]:
        """Signed distance from (x, y) to the path along the lateral axis of ``heading``.

        The line through the point perpendicular to ``heading`` is intersected with the
        path near ``hint``; the result is positive when the path lies to the left (ISO
        8855), and the chord index of the intersection is returned as the next hint. Past
        the end of an open track the last chord is extended.
        """
        return self.offset_near(x, y, heading, hint) or self.offset_far(x, y, heading, hint)

    def offset_far(self, x: float, y: float, heading: float, hint: int) -> tuple[float, int]:
        """The offset when the lateral line never meets the path near the hint (the car is
        spinning or far off): the distance along the path's normal instead."""
        p = self.project(x, y, heading, hint)
        return -p.lateral_offset, p.index
