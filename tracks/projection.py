"""Projection of a pose onto the centreline, and lateral offsets of the path along a line.

Both queries walk the polyline from a hint (the previous tick's sample index) instead of
searching globally: that keeps them fast (a few segments a tick, pure Python scalar
maths) and unambiguous where distant parts of a track come close. Offsets on each chord
are corrected by the chord's sagitta κ h² t(1 − t)/2, so that the sampled polyline
reproduces the smooth curve to well under a millimetre.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .centreline import Centreline, wrap_angle

_MAX_WALK = 400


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
    def _next(self, i: int) -> int:
        return (i + 1) % self._n if self._closed else i + 1

    def _clamp(self, i: int) -> int:
        if self._closed:
            return i % self._n
        return 0 if i < 0 else (self._n - 2 if i > self._n - 2 else i)

    def _can_step_back(self, i: int) -> bool:
        return self._closed or i > 0

    def _can_step_forward(self, i: int) -> bool:
        return self._closed or i < self._n - 2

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
        """Walk chords from ``i`` to the one whose span holds the foot of (x, y)."""
        X, Y = self._x, self._y
        moved = 0  # +1 forward, −1 back: a reversal means the point sits at a vertex
        for _ in range(_MAX_WALK):
            j = self._next(i)
            ax, ay = X[i], Y[i]
            dx, dy = X[j] - ax, Y[j] - ay
            h2 = dx * dx + dy * dy
            t = ((x - ax) * dx + (y - ay) * dy) / h2
            if t < 0.0 and self._can_step_back(i) and moved <= 0:
                i = self._clamp(i - 1)
                moved = -1
                continue
            if t > 1.0 and self._can_step_forward(i) and moved >= 0:
                i = self._clamp(i + 1)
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
        turn = wrap_angle(self._heading[j] - psi_i)
        rx, ry = x - ax, y - ay
        psi = psi_i + turn * t
        cx, cy = math.cos(psi), math.sin(psi)
        ex, ey = rx - t * dx, ry - t * dy
        t -= (ex * cx + ey * cy) / (-(dx * cx + dy * cy) + turn * (ey * cx - ex * cy))
        tc = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        psi_path = psi_i + turn * t
        ex, ey = rx - t * dx, ry - t * dy
        kappa = self._kappa[i] + (self._kappa[j] - self._kappa[i]) * tc
        offset = ey * math.cos(psi_path) - ex * math.sin(psi_path)
        offset -= 0.5 * kappa * h2 * tc * (1.0 - tc)
        s = self._s[i] + t * math.sqrt(h2)
        if self._closed:
            s %= self._length
        return Projection(s, offset, wrap_angle(heading - psi_path), i)

    def lateral_offset_along(self, x: float, y: float, heading: float, hint: int
                             ) -> tuple[float, int]:
        """Signed distance from (x, y) to the path along the lateral axis of ``heading``.

        The line through the point perpendicular to ``heading`` is intersected with the
        path near ``hint``; the result is positive when the path lies to the left (ISO
        8855), and the chord index of the intersection is returned as the next hint. Past
        the end of an open track the last chord is extended.
        """
        ex, ey = math.cos(heading), math.sin(heading)
        X, Y = self._x, self._y
        i = self._clamp(hint)

        g_i = (X[i] - x) * ex + (Y[i] - y) * ey  # how far ahead along the car's axis
        for _ in range(_MAX_WALK):
            if g_i > 0.0 and self._can_step_back(i):
                i = self._clamp(i - 1)
                g_i = (X[i] - x) * ex + (Y[i] - y) * ey
                continue
            j = self._next(i)
            g_j = (X[j] - x) * ex + (Y[j] - y) * ey
            if g_j <= 0.0 and self._can_step_forward(i):
                i, g_i = self._clamp(i + 1), g_j
                continue
            break
        else:
            # The lateral line never meets the path near the hint (the car is spinning or
            # far off): fall back to the distance along the path's normal.
            p = self.project(x, y, heading, hint)
            return -p.lateral_offset, p.index
        j = self._next(i)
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
