"""Projection of a pose onto the centreline, and lateral offsets of the path along a line.

Both queries walk the polyline from a hint (the previous tick's sample index) instead of
searching globally: that keeps them fast (a few segments a tick, pure Python scalar
maths) and unambiguous where distant parts of a track come close. Offsets on each chord
are corrected by the chord's sagitta κ h² t(1 − t)/2, so that the sampled polyline
reproduces the smooth curve to well under a millimetre.
"""

from __future__ import annotations

from math import cos, pi, sin, sqrt
from typing import NamedTuple

import numpy as np

from .centreline import Centreline

_MAX_WALK = 400
_PI, _TAU = pi, 2.0 * pi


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
        self._x, self._y, self._heading, self._kappa = centreline._lists
        self._s = centreline.s.tolist()
        self._n = centreline.size
        self._closed = centreline.closed
        self._length = centreline.length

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

    def _walk(self, x: float, y: float, i: int):
        """Walk chords from ``i`` to the one whose span holds the foot of (x, y).

        Index steps are written out, as in ``lateral_offset_along``: these run every tick.
        A closed track wraps; an open one never steps before 0 or past its last chord.
        """
        X, Y, n, closed = self._x, self._y, self._n, self._closed
        last = n - 2  # where an open track's last chord starts
        moved = 0  # +1 forward, −1 back: a reversal means the point sits at a vertex
        for _ in range(_MAX_WALK):
            j = i + 1 if i + 1 < n else 0
            ax, ay = X[i], Y[i]
            dx, dy = X[j] - ax, Y[j] - ay
            h2 = dx * dx + dy * dy
            t = ((x - ax) * dx + (y - ay) * dy) / h2
            if t < 0.0 and moved <= 0 and (closed or i > 0):
                i = i - 1 if i > 0 else n - 1
                moved = -1
                continue
            if t > 1.0 and moved >= 0 and (closed or i < last):
                i = j
                moved = 1
                continue
            return i, j, t, moved, ax, ay, dx, dy, h2
        return None

    # -- queries ------------------------------------------------------------------------
    def project(self, x: float, y: float, heading: float = 0.0, hint: int | None = None
                ) -> Projection:
        """Project the point (x, y) with ``heading`` onto the path, walking from ``hint``."""
        i = self.nearest_index(x, y, heading) if hint is None else self._clamp(hint)
        walk = self._walk(x, y, i)
        if walk is None:  # far from the hint (a jump or a spin): start again globally
            walk = self._walk(x, y, self.nearest_index(x, y))
            if walk is None:  # pragma: no cover - a global start is at most a step away
                raise RuntimeError("projection walk did not converge")
        i, j, t, moved, ax, ay, dx, dy, h2 = walk
        if moved and (t < 0.0 or t > 1.0) and (self._closed or 0 < i < self._n - 2):
            t = min(max(t, 0.0), 1.0)  # in the wedge outside a vertex: the vertex itself
        # Refine t so that the point lies on the normal of the smooth curve, whose heading
        # turns linearly along the chord (one Newton step from the chord's foot: the error
        # left is of order (Δψ·d/h)² of the chord parameter).
        psi_i = self._heading[i]
        turn = (self._heading[j] - psi_i + _PI) % _TAU - _PI  # wrap_angle, inlined
        rx, ry = x - ax, y - ay
        psi = psi_i + turn * t
        cx, cy = cos(psi), sin(psi)
        ex, ey = rx - t * dx, ry - t * dy
        t -= (ex * cx + ey * cy) / (-(dx * cx + dy * cy) + turn * (ey * cx - ex * cy))
        tc = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        psi_path = psi_i + turn * t
        ex, ey = rx - t * dx, ry - t * dy
        kappa = self._kappa[i] + (self._kappa[j] - self._kappa[i]) * tc
        offset = ey * cos(psi_path) - ex * sin(psi_path)
        offset -= 0.5 * kappa * h2 * tc * (1.0 - tc)
        s = self._s[i] + t * sqrt(h2)
        if self._closed:
            s %= self._length
        # Built in C: the NamedTuple's own __new__ is Python code (0.1 µs against 0.23).
        return tuple.__new__(Projection, (s, offset, (heading - psi_path + _PI) % _TAU - _PI, i))

    def lateral_offset_along(self, x: float, y: float, heading: float, hint: int
                             ) -> tuple[float, int]:
        """Signed distance from (x, y) to the path along the lateral axis of ``heading``.

        The line through the point perpendicular to ``heading`` is intersected with the
        path near ``hint``; the result is positive when the path lies to the left (ISO
        8855), and the chord index of the intersection is returned as the next hint. Past
        the end of an open track the last chord is extended.
        """
        ex, ey = cos(heading), sin(heading)
        X, Y, n, closed = self._x, self._y, self._n, self._closed
        last = n - 2
        i = self._clamp(hint)
        g_i = (X[i] - x) * ex + (Y[i] - y) * ey  # how far ahead along the car's axis
        for _ in range(_MAX_WALK):
            if g_i > 0.0 and (closed or i > 0):
                i = i - 1 if i > 0 else n - 1
                g_i = (X[i] - x) * ex + (Y[i] - y) * ey
                continue
            j = i + 1 if i + 1 < n else 0
            g_j = (X[j] - x) * ex + (Y[j] - y) * ey
            if g_j <= 0.0 and (closed or i < last):
                i, g_i = j, g_j
                continue
            break
        else:
            # The lateral line never meets the path near the hint (the car is spinning or
            # far off): fall back to the distance along the path's normal.
            p = self.project(x, y, heading, hint)
            return -p.lateral_offset, p.index
        j = i + 1 if i + 1 < n else 0
        denom = g_j - g_i
        t = -g_i / denom if denom != 0.0 else 0.0
        ax, ay = X[i], Y[i]
        dx, dy = X[j] - ax, Y[j] - ay
        qx, qy = ax + t * dx, ay + t * dy
        offset = (qy - y) * ex - (qx - x) * ey
        tc = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        kappa = self._kappa[i] + (self._kappa[j] - self._kappa[i]) * tc
        offset += 0.5 * kappa * (dx * dx + dy * dy) * tc * (1.0 - tc)
        return offset, i
