"""The look-ahead reference-curvature planner [thesis].

The look-ahead point lies on the car's longitudinal axis, ξla(vx) = clip(Tla·|vx|, ξmin,
ξmax) ahead of the CG; ηe,la is the path's lateral offset there (perpendicular to the
car's axis, positive to the left); dla = lr + ξla from the rear axle. The arc from the rear
axle through the path point has curvature κref = 2 ηe,la / dla² (small-offset form) or,
exactly, 2 ηe,la / (dla² + ηe,la²) (pure pursuit). κref is clipped to tan(δmax)/L.

``direction`` picks the line the point is taken along: ``body`` (the thesis's longitudinal
axis), ``velocity`` (the CG's velocity vector, course angle ψ + β) or ``rear-axle`` (the
rear axle's velocity vector, the point dla ahead of the rear axle). The arc's geometry
assumes the rear axle moves along the body axis (the thesis's assumptions (i) no tyre
slip and (ii) no body side-slip); with a rear slip angle αr the body axis points αr inside
the rear axle's path, the point lies about αr·dla inside the path point the arc needs, and
κref comes out low by about 2·αr/dla. ``rear-axle`` takes the arc's real tangent instead.

Default law clip(0.6·vx, 6, 30) m: the shortest measured to stay stable with 1.25× the
nominal actuator delay on the Gaydon-like track (docs/emrac.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

DIRECTIONS = ("body", "velocity", "rear-axle")
# below this |vx| (m/s) the velocity's direction is noise (a standing start): the body axis
DIRECTION_MIN_SPEED = 1.0


@dataclass(frozen=True)
class LookAhead:
    """ξla(vx) = clip(``time``·|vx|, ``minimum``, ``maximum``) (s, m, m); ``exact`` picks the
    pure-pursuit form."""

    time: float = field(default=0.6, metadata={
        "doc": "look-ahead time: ξla = clip(time·vx, minimum, maximum) ahead of the CG",
        "unit": "s", "range": "(0, 10]"})
    minimum: float = field(default=6.0, metadata={
        "doc": "shortest look-ahead distance", "unit": "m", "range": "(0, 500]"})
    maximum: float = field(default=30.0, metadata={
        "doc": "longest look-ahead distance", "unit": "m", "range": "(0, 500]"})
    exact: bool = field(default=False, metadata={
        "doc": "the exact (pure-pursuit) form of the reference curvature"})
    direction: str = field(default="body", metadata={
        "doc": "the line the look-ahead point is taken along: body (the car's longitudinal "
               "axis, the thesis), velocity (the CG's velocity vector) or rear-axle (the "
               "rear axle's velocity vector, the arc's real tangent under rear slip)",
        "choices": DIRECTIONS})
    slip_time_constant: float = field(default=0.5, metadata={
        "doc": "the low-pass time constant of the slip angle the velocity directions turn "
               "the point by: the slip of the corner, not of the car's fast motion (0: "
               "unfiltered, which feeds the yaw rate back into κref)",
        "unit": "s", "range": "[0, 10]"})

    def __post_init__(self) -> None:
        if not self.time > 0:
            raise ValueError(f"time must be > 0 s, got {self.time}")
        if not self.minimum > 0:
            raise ValueError(f"minimum must be > 0 m, got {self.minimum}")
        if self.minimum > self.maximum:
            raise ValueError(f"minimum {self.minimum:g} m exceeds maximum {self.maximum:g} m")
        if not 0 <= self.slip_time_constant <= 10:
            raise ValueError(f"slip_time_constant must be in [0, 10] s, got "
                             f"{self.slip_time_constant}")
        if self.direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {', '.join(DIRECTIONS)}, "
                             f"got {self.direction!r}")


class LookAheadPlanner:
    """κref from the look-ahead offset; ``period`` (s) is the tick the slip filter of the
    velocity directions steps at (``point`` is called once a tick)."""

    def __init__(self, lookahead: LookAhead, lr: float, max_curvature: float,
                 period: float = 0.01):
        self.lookahead, self.lr, self.max_curvature = lookahead, lr, max_curvature
        tau = lookahead.slip_time_constant
        self._blend = 1.0 if tau <= period else period / tau
        self._slip = 0.0  # the filtered course angle of the point's line, from ψ (rad)
        # Plain attributes and comparisons for the tick (each min/max call costs more).
        self._time, self._minimum = lookahead.time, lookahead.minimum
        self._maximum = lookahead.maximum

    def distance_ahead_of_cg(self, vx: float) -> float:
        """ξla (m)."""
        xi = self._time * abs(vx)
        return self._minimum if xi < self._minimum else (self._maximum if xi > self._maximum
                                                         else xi)

    def lookahead_distance(self, vx: float) -> float:
        """dla = lr + ξla (m)."""
        return self.lr + self.distance_ahead_of_cg(vx)

    def reset(self) -> None:
        """Forget the filtered slip angle (a new run)."""
        self._slip = 0.0

    @property
    def along_body(self) -> bool:
        """Whether the point lies on the body axis (the default; the tick's cheap path)."""
        return self.lookahead.direction == "body"

    def point(self, x: float, y: float, yaw: float, vx: float, vy: float, yaw_rate: float,
              distance_ahead_of_cg: float) -> tuple[float, float, float]:
        """The look-ahead point (x, y) and the heading (rad) its offset ηe,la is measured
        across, for a car at (x, y) with yaw ψ, body velocities vx, vy (m/s) and yaw rate
        rz (rad/s), ξla ahead of the CG.

        body: ξla along ψ. velocity: ξla along the CG's course ψ + atan(vy/vx).
        rear-axle: dla = lr + ξla from the rear axle along its course
        ψ + atan((vy − lr·rz)/vx), which is −αr, the rear slip angle, in the
        single-track convention. The course angle from ψ is low-passed (time constant
        ``slip_time_constant``): unfiltered, its −lr·rz/vx feeds the yaw rate straight
        back into κref, and on ``gaydon`` the car spins in the first corner."""
        direction = self.lookahead.direction
        if direction == "body":
            return (x + distance_ahead_of_cg * math.cos(yaw),
                    y + distance_ahead_of_cg * math.sin(yaw), yaw)
        lr = self.lr
        lateral = vy if direction == "velocity" else vy - lr * yaw_rate
        # a standing start has no course to speak of: the body axis until it moves
        slip = math.atan(lateral / abs(vx)) if abs(vx) >= DIRECTION_MIN_SPEED else 0.0
        self._slip += self._blend * (slip - self._slip)
        heading = yaw + self._slip
        if direction == "velocity":
            return (x + distance_ahead_of_cg * math.cos(heading),
                    y + distance_ahead_of_cg * math.sin(heading), heading)
        rear_x, rear_y = x - lr * math.cos(yaw), y - lr * math.sin(yaw)
        d = lr + distance_ahead_of_cg
        return rear_x + d * math.cos(heading), rear_y + d * math.sin(heading), heading

    def curvature(self, lookahead_offset: float, vx: float,
                  distance_ahead_of_cg: float | None = None) -> float:
        """κref (1/m) from the path's offset ηe,la at the look-ahead point (ξla may be passed
        in when the caller has it already)."""
        xi = self.distance_ahead_of_cg(vx) if distance_ahead_of_cg is None \
            else distance_ahead_of_cg
        d = self.lr + xi
        if self.lookahead.exact:
            kappa = 2.0 * lookahead_offset / (d * d + lookahead_offset * lookahead_offset)
        else:
            kappa = 2.0 * lookahead_offset / (d * d)
        limit = self.max_curvature
        return -limit if kappa < -limit else (limit if kappa > limit else kappa)
