"""The EMRAC lateral controller (extended model reference adaptive control, EMRAC.md §5).

    xe = xm − x,   ye = Ce xe,   Ce = Bᵀ P
    K  = KI  + β ye xᵀ           K̇I  = α ye xᵀ   − σ (KI  − K0)
    KR = KRI + β ye κref         K̇RI = α ye κref − σ (KRI − KR0)
    φN = KN ye / (|ye| + ε)      K̇N  = αN |ye|   − σN KN,   0 ≤ KN ≤ KN,max
    u  = δf,des = sat(K x + KR κref + φN)

The nominal design (K0, KR0, Am, Bm, Ce) is scheduled on speed, and the integral gains
adapt their deviation from it (ΔK = KI − K0(vx)), so σ-modification leaks that deviation
to zero and scheduling keeps working. Gains are clamped element-wise (|ΔK| ≤ b|K0|),
adaptation is frozen below ``freeze_speed`` and while the output saturates
(anti-windup), and the reference model is propagated exactly (zero-order hold).

ηe and Δψ are the controller's own states, integrated from the measured vy, rz, vx and
κref; the controller never sees path coordinates [thesis]. With the lag actuator model
the fifth state is the measured applied steering angle; otherwise it is the model's own
(exactly integrated from the command).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .design import DesignSchedule, DesignWeights, cached_schedule
from .interface import Measurement
from .model import VehicleParams


@dataclass(frozen=True)
class AdaptationGains:
    """α (``alpha``), β = ``beta_ratio``·α, αN (``switching_rate``), σ (``leakage``, 1/s),
    σN (``switching_leakage``, 1/s), ε (``switching_width``), KN,max (``switching_gain_max``,
    rad), the element-wise bound factor b (``gain_bound``) and ``freeze_speed`` (m/s)."""

    alpha: float = 1.0
    beta_ratio: float = 0.1
    switching_rate: float = 0.02
    leakage: float = 0.05
    switching_leakage: float = 0.5
    switching_width: float = 0.01
    switching_gain_max: float = 0.02
    gain_bound: float = 3.0
    freeze_speed: float = 3.0

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number ≥ 0, got {value!r}")
        if self.switching_width <= 0:
            raise ValueError("switching_width ε must be > 0")


class Emrac:
    """EMRAC steering controller behind the shared ``Controller`` interface."""

    name = "emrac"

    def __init__(self, params: VehicleParams, period: float = 0.01,
                 gains: AdaptationGains | None = None, weights: DesignWeights | None = None,
                 adapt: bool = True):
        if not period > 0:
            raise ValueError(f"the controller period must be positive, got {period}")
        self.params, self.period = params, period
        self.gains = gains or AdaptationGains()
        self.weights = weights or DesignWeights()
        self.adapt = adapt
        self.schedule: DesignSchedule = cached_schedule(params, period, self.weights)
        n = self.n = params.state_size
        self._row = np.empty(self.schedule.table.shape[1])
        self.x, self.xm, self.xe = np.zeros(n), np.zeros(n), np.zeros(n)
        self.delta_gain = np.zeros(n)  # ΔKI = KI − K0(vx)
        self.K = np.zeros(n)
        self._bound = np.zeros(n)
        self._tmp = np.zeros(n)
        self._use_measured_steering = params.actuator_model == "lag"
        tau = params.actuator_time_constant
        self._actuator_decay = {"lag": math.exp(-period / tau) if tau > 0 else 0.0,
                                "pade": math.exp(-2 * period / tau) if tau > 0 else 0.0,
                                "none": 0.0}[params.actuator_model]
        self.reset()

    # -- interface -----------------------------------------------------------------------
    def reset(self) -> None:
        for arr in (self.x, self.xm, self.xe, self.delta_gain, self.K):
            arr[:] = 0.0
        self.delta_reference_gain = 0.0
        self.reference_gain = 0.0
        self.switching_gain = 0.0
        self.switching = 0.0
        self.ye = 0.0
        self.u = 0.0
        self.reference_curvature = 0.0
        self.saturated = False
        self._kappa_prev = 0.0
        self._started = False

    def step(self, m: Measurement) -> float:
        g, n, T = self.gains, self.n, self.period
        vx = m.vx
        sch = self.schedule
        row = sch.row(vx, self._row)
        K0 = row[sch.sl_K0]
        KR0 = row[sch.sl_KR0]
        Ce = row[sch.sl_Ce]
        x = self.x
        # 1. The controller's own path states over the last period (forward Euler).
        if self._started:
            x[2] += T * (x[0] + vx * x[3])
            x[3] += T * (x[1] - vx * self._kappa_prev)
        x[0], x[1] = m.vy, m.yaw_rate
        if n == 5:
            if self._use_measured_steering:
                x[4] = m.steering
            elif self._started:
                a = self._actuator_decay
                x[4] = a * x[4] + (1.0 - a) * self.u
        kappa = m.reference_curvature
        if not self._started:
            self.xm[:] = x  # the reference model starts where the car is
            self._started = True
        # 2.–3. Model-following error and adaptation.
        xe = np.subtract(self.xm, x, out=self.xe)
        ye = float(Ce @ xe)
        adapting = self.adapt and vx >= g.freeze_speed and not self.saturated
        if adapting:
            dk = self.delta_gain
            dk *= 1.0 - T * g.leakage
            np.multiply(x, T * g.alpha * ye, out=self._tmp)
            dk += self._tmp
            np.multiply(np.abs(K0, out=self._bound), g.gain_bound, out=self._bound)
            np.clip(dk, -self._bound, self._bound, out=dk)
            dkr = self.delta_reference_gain * (1.0 - T * g.leakage) + T * g.alpha * ye * kappa
            bound = g.gain_bound * abs(KR0)
            self.delta_reference_gain = min(max(dkr, -bound), bound)
            kn = self.switching_gain * (1.0 - T * g.switching_leakage) \
                + T * g.switching_rate * abs(ye)
            self.switching_gain = min(max(kn, 0.0), g.switching_gain_max)
        beta = g.beta_ratio * g.alpha if self.adapt else 0.0
        K = np.add(K0, self.delta_gain, out=self.K)
        if beta:
            np.multiply(x, beta * ye, out=self._tmp)
            K += self._tmp
        KR = KR0 + self.delta_reference_gain + beta * ye * kappa
        phi = self.switching_gain * ye / (abs(ye) + g.switching_width)
        # 4. Output with amplitude and rate saturation.
        u = float(K @ x) + KR * kappa + phi
        p = self.params
        rate = p.steer_rate_limit * T
        lo = max(-p.steer_limit, self.u - rate)
        hi = min(p.steer_limit, self.u + rate)
        self.saturated = u < lo or u > hi
        u = min(max(u, lo), hi)
        # 5. Reference model, exact over the next period.
        xm = self.xm
        phi_d = row[sch.sl_Phi].reshape(n, n)
        np.dot(phi_d, xm, out=self._tmp)
        np.multiply(row[sch.sl_Gamma], kappa, out=xm)
        xm += self._tmp
        self.ye, self.reference_gain, self.switching, self.u = ye, KR, phi, u
        self.reference_curvature = kappa
        self._kappa_prev = kappa
        return u

    def record_shapes(self) -> dict[str, tuple[int, ...]]:
        n = self.n
        return {"x": (n,), "xm": (n,), "xe": (n,), "ye": (), "K": (n,), "KR": (),
                "KN": (), "phi": (), "u": (), "delta_K": (n,), "delta_KR": ()}

    def record(self) -> dict:
        return {"x": self.x, "xm": self.xm, "xe": self.xe, "ye": self.ye, "K": self.K,
                "KR": self.reference_gain, "KN": self.switching_gain, "phi": self.switching,
                "u": self.u, "delta_K": self.delta_gain, "delta_KR": self.delta_reference_gain}

    # -- inspection ----------------------------------------------------------------------
    def gains_within_bounds(self, vx: float) -> bool:
        d = self.schedule.at(max(vx, 1e-3))
        g = self.gains
        ok_k = np.all(np.abs(self.delta_gain) <= g.gain_bound * np.abs(d["K0"]) + 1e-12)
        ok_kr = abs(self.delta_reference_gain) <= g.gain_bound * abs(d["KR0"]) + 1e-12
        return bool(ok_k and ok_kr and 0.0 <= self.switching_gain <= g.switching_gain_max)
