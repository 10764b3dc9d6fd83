"""Baseline lateral controllers behind the shared interface, for comparison with EMRAC.

Each uses the same measurements as EMRAC under identical conditions; their gains follow a
stated rule, not a tuning to one scenario.

- ``PurePursuit``: steer along the arc through the rear axle and the look-ahead point of
  the same look-ahead law as EMRAC's planner: κ = 2 ηe,la / (dla² + ηe,la²) (exact pure
  pursuit), δ = atan(L κ). No gain to choose: the look-ahead law is the gain.
- ``Stanley``: δ = −Δψ + atan(k ηfa / (ks + vx)) + atan(L κdes) (Thrun et al. 2006, with the
  path-curvature feedforward of Snider 2009), ηfa the path's offset from the front axle
  along the car's lateral axis. Rule: k = 1 s⁻¹, so the linearised cross-track error decays
  as ė ≈ −k e with a 1 s time constant at speed; ks = 1 m/s keeps the law finite at rest.
- ``Lqr``: the EMRAC reference-model design without adaptation, u = K0(vx) x + KR0(vx)
  κref: EMRAC's own ablation (the same weights and schedule).

All saturate the command at ±δmax and its rate at the vehicle's steering-rate limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .adaptive import Emrac
from .design import DesignWeights
from .interface import Measurement
from .model import VehicleParams, saturate_steering


class _Saturating:
    """Shared output saturation and the one-value record of a non-adaptive controller."""

    needs_front_axle = False

    def __init__(self, params: VehicleParams, period: float):
        if not period > 0:
            raise ValueError(f"the controller period must be positive, got {period}")
        self.params, self.period = params, period
        self.reset()

    def reset(self) -> None:
        self.u = 0.0
        self.saturated = False
        self.record_row = [0.0, 0.0]

    def _saturate(self, u: float) -> float:
        p = self.params
        self.u, self.saturated = saturate_steering(u, self.u, p.steer_limit,
                                                   p.steer_rate_limit * self.period)
        return self.u

    def record_shapes(self) -> dict[str, tuple[int, ...]]:
        return {"u": (), "u_unsaturated": ()}

    def record_units(self) -> dict[str, str]:
        return {"u": "rad", "u_unsaturated": "rad"}

    def record(self) -> dict:
        return {"u": self.record_row[0], "u_unsaturated": self.record_row[1]}


class PurePursuit(_Saturating):
    name = "pure-pursuit"

    def step(self, m: Measurement) -> float:
        d, eta = m.lookahead_distance, m.lookahead_offset
        kappa = 2.0 * eta / (d * d + eta * eta)
        raw = math.atan(self.params.wheelbase * kappa)
        u = self._saturate(raw)
        self.record_row = [u, raw]
        return u


@dataclass(frozen=True)
class BaselineGains:
    """The baselines' own settings (the look-ahead is the planner's)."""

    stanley_gain: float = field(default=1.0, metadata={
        "doc": "Stanley's k in δ = −Δψ + atan(k·e / (ks + vx))", "range": "(0, 100]"})
    stanley_softening: float = field(default=1.0, metadata={
        "doc": "Stanley's softening speed ks", "unit": "m/s", "range": "(0, 100]"})


class Stanley(_Saturating):
    name = "stanley"
    needs_front_axle = True

    def __init__(self, params: VehicleParams, period: float,
                 gain: float = BaselineGains.stanley_gain,
                 softening: float = BaselineGains.stanley_softening):
        if not (gain > 0 and softening > 0):
            raise ValueError("Stanley needs a positive gain and softening speed")
        self.gain, self.softening = gain, softening
        super().__init__(params, period)

    def step(self, m: Measurement) -> float:
        raw = (-m.heading_error
               + math.atan(self.gain * m.front_axle_offset / (self.softening + abs(m.vx)))
               + math.atan(self.params.wheelbase * m.path_curvature))
        u = self._saturate(raw)
        self.record_row = [u, raw]
        return u


class Lqr(Emrac):
    """The scheduled LQR reference-model design K0, KR0 with adaptation switched off."""

    name = "lqr"

    def __init__(self, params: VehicleParams, period: float = 0.01,
                 weights: DesignWeights | None = None):
        super().__init__(params, period, weights=weights, adapt=False)
