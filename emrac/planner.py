"""The look-ahead reference-curvature planner [thesis].

The look-ahead point lies on the car's longitudinal axis, ξla(vx) = clip(Tla·|vx|, ξmin,
ξmax) ahead of the CG; ηe,la is the path's lateral offset there (perpendicular to the
car's axis, positive to the left); dla = lr + ξla from the rear axle. The arc from the rear
axle through the path point has curvature κref = 2 ηe,la / dla² (small-offset form) or,
exactly, 2 ηe,la / (dla² + ηe,la²) (pure pursuit). κref is clipped to tan(δmax)/L.

Default law clip(0.6·vx, 6, 30) m: the shortest measured to stay stable with 1.25× the
nominal actuator delay on the Gaydon-like track (docs/emrac.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field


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

    def __post_init__(self) -> None:
        if not self.time > 0:
            raise ValueError(f"time must be > 0 s, got {self.time}")
        if not self.minimum > 0:
            raise ValueError(f"minimum must be > 0 m, got {self.minimum}")
        if self.minimum > self.maximum:
            raise ValueError(f"minimum {self.minimum:g} m exceeds maximum {self.maximum:g} m")


class LookAheadPlanner:
    def __init__(self, lookahead: LookAhead, lr: float, max_curvature: float):
        self.lookahead, self.lr, self.max_curvature = lookahead, lr, max_curvature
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
