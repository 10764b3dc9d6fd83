"""The EMRAC lateral controller (extended model reference adaptive control, docs/emrac.md).

    xe = xm − x,   ye = Ce xe,   Ce = Bᵀ P
    K  = KI  + β ye xᵀ           K̇I  = α ye xᵀ   − σ (KI  − K0)
    KR = KRI + β ye κref         K̇RI = α ye κref − σ (KRI − KR0)
    φN = KN ye / (|ye| + ε)      K̇N  = αN |ye|   − σN KN,   0 ≤ KN ≤ KN,max
    u  = δf,des = sat(K x + KR κref + φN)

α, β and αN are weighted by w ∈ [0, 1], the share of the lateral acceleration the linear
model predicts that the car delivers (``linear_weight``): adaptation acts where the plant
behaves like the model it was derived for, and leaks back to the design where the tyres
have left their linear range (docs/emrac.md, "Where the model holds"). The switching
action's weight also closes where the car delivers far more than the model predicts.
Above ``normalised_speed`` vn the rates are scaled by ‖Ce(vn)‖/‖Ce(vx)‖: the error output
grows with speed, and with it the law's effective rate.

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
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from operator import sub
from typing import Any

import numpy as np

from . import _law, recording
from .design import DesignSchedule, DesignWeights, cached_schedule
from .interface import Measurement, RecordLayout, record_slices, record_width
from .model import PathStates, VehicleParams, saturate_steering


@dataclass(frozen=True)
class AdaptationGains:
    """α (``alpha``), β = ``beta_ratio``·α, αN (``switching_rate``), σ (``leakage``, 1/s),
    σN (``switching_leakage``, 1/s), ε (``switching_width``), KN,max (``switching_gain_max``,
    rad), the element-wise bound factor b (``gain_bound``) and ``freeze_speed`` (m/s).

    The linear-range weight w: ρ = ⟨ay⟩/⟨ay,lin⟩, the measured lateral acceleration over
    the model's prediction at the measured slip angles, both low-passed over
    ``linear_share_window`` (s) and judged where |⟨ay,lin⟩| ≥ ``linear_share_min_accel``
    (m/s²); w rises linearly from 0 at ρ = ``linear_share_low`` to 1 at
    ``linear_share_high``. ``linear_share_high`` = 0 turns the weighting off (w = 1).

    The switching action's weight wN = min(w, wu): above the model, wu falls linearly from
    1 at ρ = ``switching_share_falloff`` to 0 at ``switching_share_ceiling`` (0: wN = w). A
    car that delivers far more than the model predicts answers the steering far more
    strongly than the model; the switching action, a high gain on the sign of ye tuned on
    the model's loop, then excites its yaw mode, while the integral law is what adapts the
    gains to such a car (docs/emrac.md, "Where the model holds").

    Normalised adaptation: above ``normalised_speed`` (m/s) the rates α, β and αN are
    scaled by ‖Ce(vn)‖/‖Ce(vx)‖, so the effective rate of the law stays at its value at vn
    while the error output Ce grows with speed (0: no normalisation)."""

    alpha: float = field(default=1.0, metadata={
        "doc": "α: adaptation rate of the state and reference gains", "range": "[0, 1e6]"})
    beta_ratio: float = field(default=0.1, metadata={
        "doc": "β/α: the proportional part of the adaptive law", "range": "[0, 1e3]"})
    switching_rate: float = field(default=0.02, metadata={
        "doc": "αN: adaptation rate of the switching gain", "range": "[0, 1e3]"})
    leakage: float = field(default=0.05, metadata={
        "doc": "σ: σ-modification, leaks ΔK and KR towards their design", "unit": "1/s",
        "range": "[0, 1e3]"})
    switching_leakage: float = field(default=0.5, metadata={
        "doc": "σN: leakage of the switching gain", "unit": "1/s", "range": "[0, 1e3]"})
    switching_width: float = field(default=0.01, metadata={
        "doc": "ε: width of the switching action's smooth sign", "range": "(0, 1e3]"})
    switching_gain_max: float = field(default=0.02, metadata={
        "doc": "KN,max: bound of the switching gain", "unit": "rad", "range": "[0, 1]"})
    gain_bound: float = field(default=3.0, metadata={
        "doc": "b: element-wise bound |ΔK| ≤ b·|K0|", "range": "[0, 100]"})
    freeze_speed: float = field(default=3.0, metadata={
        "doc": "adaptation is frozen below this speed", "unit": "m/s", "range": "[0, 50]"})
    linear_share_low: float = field(default=0.8, metadata={
        "doc": "adaptation weight w is 0 where the car delivers this share ρ of the linear "
               "model's lateral acceleration or less", "range": "[0, 10]"})
    linear_share_high: float = field(default=0.9, metadata={
        "doc": "w is 1 from this share on (0: no weighting, w = 1)", "range": "[0, 10]"})
    linear_share_window: float = field(default=2.0, metadata={
        "doc": "low-pass window of both accelerations", "unit": "s", "range": "(0, 100]"})
    linear_share_min_accel: float = field(default=0.5, metadata={
        "doc": "below this predicted lateral acceleration w is held", "unit": "m/s²",
        "range": "[0, 100]"})
    switching_share_falloff: float = field(default=1.6, metadata={
        "doc": "above the model: the switching action's weight falls from 1 at this share "
               "ρ (the car delivering more lateral acceleration than the model predicts)",
        "range": "[0, 10]"})
    switching_share_ceiling: float = field(default=1.8, metadata={
        "doc": "the switching action's weight is 0 from this share ρ on, and its gain "
               "leaks away (0: it has the weight w of the other gains)", "range": "[0, 10]"})
    normalised_speed: float = field(default=26.0, metadata={
        "doc": "above this speed the adaptation rates are scaled by ‖Ce(vn)‖/‖Ce(vx)‖, "
               "holding the law's effective rate while Ce grows with speed (0: off)",
        "unit": "m/s", "range": "[0, 50]"})

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number ≥ 0, got {value!r}")
        if self.switching_width <= 0:
            raise ValueError("switching_width ε must be > 0")
        if self.linear_share_high > 0:
            if not self.linear_share_low < self.linear_share_high:
                raise ValueError(f"linear_share_low {self.linear_share_low:g} must be below "
                                 f"linear_share_high {self.linear_share_high:g} (or set "
                                 "linear_share_high = 0: no weighting)")
            if self.linear_share_window <= 0:
                raise ValueError("linear_share_window must be > 0 s")
            if self.switching_share_ceiling > 0:  # each message names the key out of order
                if not self.linear_share_high < self.switching_share_falloff:
                    raise ValueError(f"switching_share_falloff {self.switching_share_falloff:g}"
                                     f" must be above linear_share_high "
                                     f"{self.linear_share_high:g} (or set "
                                     "switching_share_ceiling = 0: no upper side)")
                if not self.switching_share_falloff < self.switching_share_ceiling:
                    raise ValueError(f"switching_share_ceiling {self.switching_share_ceiling:g}"
                                     " must be above switching_share_falloff "
                                     f"{self.switching_share_falloff:g} (or 0: no upper side)")


def _record_shapes(n: int) -> dict[str, tuple[int, ...]]:
    """x, xm, xe (= xm − x), ye, K, KR, KN, φN, u, ΔK, ΔKR, the linear share ρ (as last
    judged; 1 before the first judgement) and the weight w: the per-tick record."""
    return {"x": (n,), "xm": (n,), "xe": (n,), "ye": (), "K": (n,), "KR": (), "KN": (),
            "phi": (), "u": (), "delta_K": (n,), "delta_KR": (), "linear_share": (),
            "linear_weight": ()}


def _dot(a: list, b: list) -> float:
    """Σ a·b, added left to right from 0.0: the order the compiled tick keeps (``sum()``
    of floats is compensated from Python 3.12 on, which the C would not match)."""
    total = 0.0
    for ai, bi in zip(a, b, strict=True):
        total += ai * bi
    return total


def _propagate(phi: list, gamma: list, xm: list, kappa: float, n: int) -> list:
    """xm ← Φ xm + Γ κref, with Φ row-major.

    Written out for the five-state model: a 5×5 product in plain floats costs about a
    microsecond, a fifth of numpy's per-call overhead or of a generic loop over slices."""
    if n == 5:
        m0, m1, m2, m3, m4 = xm
        p, g = phi, gamma
        return [p[0] * m0 + p[1] * m1 + p[2] * m2 + p[3] * m3 + p[4] * m4 + g[0] * kappa,
                p[5] * m0 + p[6] * m1 + p[7] * m2 + p[8] * m3 + p[9] * m4 + g[1] * kappa,
                p[10] * m0 + p[11] * m1 + p[12] * m2 + p[13] * m3 + p[14] * m4 + g[2] * kappa,
                p[15] * m0 + p[16] * m1 + p[17] * m2 + p[18] * m3 + p[19] * m4 + g[3] * kappa,
                p[20] * m0 + p[21] * m1 + p[22] * m2 + p[23] * m3 + p[24] * m4 + g[4] * kappa]
    return [_dot(phi[r * n:(r + 1) * n], xm) + gamma[r] * kappa for r in range(n)]


# The state the compiled tick keeps, read through ``Emrac.__getattr__``.
_COMPILED_STATE = frozenset({
    "ye", "u", "delta_reference_gain", "reference_gain", "switching_gain", "switching",
    "reference_curvature", "saturated", "linear_share", "linear_weight", "switching_weight"})

LATTICE_STEP = 0.01  # m/s between the rows a controller tick looks up


@lru_cache(maxsize=8)  # a lattice is ≈5 MB of floats
def _lattice(sch: DesignSchedule, gain_bound: float,
             normalised_speed: float = 0.0) -> tuple[list[tuple], np.ndarray, np.ndarray]:
    """The schedule's packed rows extended with the gain bounds b|K0| and b|KR0|
    (interpolated from the grid's bounds: an upper envelope of b|K0(vx)|), then
    interpolated linearly onto a lattice ``LATTICE_STEP`` apart: a tick takes the nearest
    lattice row, a lookup rather than 47 interpolations (the row is then at most half a
    step's speed off, which moves the closed-loop figures in their fifth digit).

    Returns each row split into plain-float parts for the tick (K0, KR0, Ce, Φ row-major,
    Γ, the ΔK bounds, the ΔKR bound and the rates' normalisation ‖Ce(vn)‖/‖Ce‖, exactly 1
    at and below vn = ``normalised_speed`` or everywhere when it is 0), and the bound
    columns as an array (rows × n + 1) for checking a whole trace, and the whole lattice
    as one float64 array in the parts' order, for the compiled tick. Cached: several
    controllers of one run set share it, read-only."""
    speeds, n = sch.speeds, sch.n
    if not np.allclose(np.diff(speeds), speeds[1] - speeds[0]):
        raise ValueError("the EMRAC schedule needs a uniform speed grid")
    bound = gain_bound * np.abs(sch.table[:, sch.sl_K0])
    kr_bound = gain_bound * np.abs(sch.table[:, sch.sl_KR0])
    table = np.hstack([sch.table, bound, kr_bound[:, None]])
    steps = int(round((speeds[-1] - speeds[0]) / LATTICE_STEP))
    lattice_speeds = speeds[0] + LATTICE_STEP * np.arange(steps + 1)
    lattice = np.stack([np.interp(lattice_speeds, speeds, column) for column in table.T],
                       axis=1)
    w = sch.table.shape[1]
    scale = np.ones(len(lattice_speeds))
    if normalised_speed > 0:
        norms = np.linalg.norm(lattice[:, sch.sl_Ce], axis=1)
        i = min(int(round((normalised_speed - speeds[0]) / LATTICE_STEP)), steps)
        if i >= 0:  # the rows above vn, to vn's row (beyond the grid's top: none)
            scale[i + 1:] = norms[i] / norms[i + 1:]
        else:  # vn below the grid: every row is above it, normalised to the first
            scale[:] = norms[0] / norms
    rows = [(r[sch.sl_K0], r[sch.sl_KR0], r[sch.sl_Ce], r[sch.sl_Phi], r[sch.sl_Gamma],
             r[w:w + n], r[w + n], f) for r, f in zip(lattice.tolist(), scale.tolist(),
                                                      strict=True)]
    bounds = lattice[:, w:].copy()
    bounds.flags.writeable = False
    packed = np.ascontiguousarray(np.column_stack([lattice, scale]))
    packed.flags.writeable = False
    return rows, bounds, packed


class Emrac:
    """EMRAC steering controller behind the shared ``Controller`` interface.

    A tick works on plain Python floats (``_step_python``): with five states, numpy's
    per-call overhead would cost more than the arithmetic. ``compiled`` (the default) runs
    the same tick in C instead (``emrac/_law.c``: the same operations in the same order,
    so the same commands bit for bit, at a fraction of the cost in the closed loop); its
    state is then read from the compiled tick. The vectors are exposed as arrays for
    inspection.

    The settings (``gains``, ``params``, ``period``, ``adapt``) are read when the
    controller is built: the compiled tick holds them as constants. To try other settings
    build another controller.
    """

    name = "emrac"
    needs_front_axle = False

    def __init__(self, params: VehicleParams, period: float = 0.01,
                 gains: AdaptationGains | None = None, weights: DesignWeights | None = None,
                 adapt: bool = True, compiled: bool = True):
        if not period > 0:
            raise ValueError(f"the controller period must be positive, got {period}")
        self.params, self.period = params, period
        self.gains = gains or AdaptationGains()
        self.weights = weights or DesignWeights()
        self.adapt = adapt
        self.compiled = compiled
        self.schedule: DesignSchedule = cached_schedule(params, period, self.weights)
        self.n = params.state_size
        self._shapes = _record_shapes(self.n)
        self._states = PathStates(params, period)
        self._prepare_tables()
        self.reset()

    def _prepare_tables(self) -> None:
        sch, g = self.schedule, self.gains
        self._rows, self._bounds, packed = _lattice(sch, g.gain_bound, g.normalised_speed)
        self._v0, self._inv_step = float(sch.speeds[0]), 1.0 / LATTICE_STEP
        self._last = len(self._rows) - 1
        T = self.period
        self._leak = 1.0 - T * g.leakage
        self._rate = T * g.alpha
        self._switch_leak = 1.0 - T * g.switching_leakage
        self._switch_rate = T * g.switching_rate
        self._beta = g.beta_ratio * g.alpha if self.adapt else 0.0
        self._limit = self.params.steer_limit
        self._max_step = self.params.steer_rate_limit * T
        # The linear-range weight: the model's axle stiffnesses per unit mass, and the
        # low-pass's decay per tick.
        p = self.params
        self._weighted = g.linear_share_high > 0
        self._cf_m = p.cf / p.mass
        self._cr_m = p.cr / p.mass
        self._share_decay = math.exp(-T / g.linear_share_window) if self._weighted else 0.0
        self._ceiling = g.switching_share_ceiling if self._weighted else 0.0
        # The compiled tick, on the same lattice and constants (not for a subclass that
        # changes the Python tick: it would not run).
        self._tick = None
        cls = type(self)
        if self.compiled and cls._step_python is Emrac._step_python and \
                cls._linear_weight is Emrac._linear_weight and \
                cls._lattice_index is Emrac._lattice_index:
            self._tick = _law.Tick(packed, self.n, self._law_constants())

    def _law_constants(self) -> tuple[float, ...]:
        """The compiled tick's constants, in ``emrac/_law.c``'s order."""
        g, p, states = self.gains, self.params, self._states
        return (self._v0, self._inv_step, self.period, self._leak, self._rate,
                self._switch_leak, self._switch_rate, self._beta, self._limit,
                self._max_step, g.freeze_speed, g.switching_gain_max, g.switching_width,
                float(self.adapt), float(self._weighted), self._cf_m, self._cr_m,
                self._share_decay, self._ceiling, p.lf, p.lr, g.linear_share_min_accel,
                g.linear_share_low, g.linear_share_high, g.switching_share_falloff,
                float(states._measured_steering), states._decay)

    # -- interface -----------------------------------------------------------------------
    def reset(self) -> None:
        self.record_row = [0.0] * record_width(self._shapes)
        if self._tick is not None:  # the state is the compiled tick's (``__getattr__``)
            self._tick.reset()
            return
        n = self.n
        self._states.reset()
        self._xm = [0.0] * n
        self._K = [0.0] * n
        self._dk = [0.0] * n  # ΔKI = KI − K0(vx)
        self.delta_reference_gain = 0.0
        self.reference_gain = 0.0
        self.switching_gain = 0.0
        self.switching = 0.0
        self.ye = 0.0
        self.u = 0.0
        self.reference_curvature = 0.0
        self.saturated = False
        self._vy_prev: float | None = None
        self._ay_mean = self._ay_lin_mean = 0.0  # ⟨ay⟩ and ⟨ay,lin⟩
        self.linear_share = 1.0
        self.linear_weight = 1.0
        self.switching_weight = 1.0  # wN

    def step(self, m: Measurement) -> float:
        tick = self._tick
        if tick is None:
            return self._step_python(m)
        u = tick.step(m.vx, m.vy, m.yaw_rate, m.steering, m.reference_curvature)
        self.record_row = tick.row
        return u

    def __getattr__(self, name: str) -> Any:
        """The compiled tick's state (ye, u, the gains, ρ, w, …) under the names the
        Python tick keeps it by."""
        tick = self.__dict__.get("_tick")
        if tick is not None and name in _COMPILED_STATE:
            return getattr(tick, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __getstate__(self) -> dict:
        """The settings and the state: the design schedule and its lattice (megabytes,
        derived from the settings) and the compiled tick are rebuilt on loading, through
        the caches the controllers of one process share; the tick's state is carried."""
        state = self.__dict__.copy()
        for derived in ("schedule", "_rows", "_bounds"):
            del state[derived]
        tick = state.pop("_tick", None)
        if tick is not None:
            state["_tick_state"] = tick.state()
        return state

    def __setstate__(self, state: dict) -> None:
        saved = state.pop("_tick_state", None)
        self.__dict__.update(state)
        self.schedule = cached_schedule(self.params, self.period, self.weights)
        self._prepare_tables()
        if saved is not None:
            self._tick.load(saved)

    def _step_python(self, m: Measurement) -> float:
        """The tick, in Python: the law as written in the module's docstring."""
        g, n = self.gains, self.n
        vx = m.vx
        # The scheduled design at this speed.
        K0, KR0, Ce, Phi, Gamma, bound, kr_bound, norm = self._rows[self._lattice_index(vx)]
        # 1. The controller's own path states over the last period (forward Euler).
        first = not self._states.started
        x = self._states.update(m, self.u)
        kappa = m.reference_curvature
        if first:
            self._xm = list(x)  # the reference model starts where the car is
        xm = self._xm
        # 2.–3. Model-following error and adaptation, weighted by how linear the car is.
        xe = list(map(sub, xm, x))
        ye = _dot(Ce, xe)
        w = self._linear_weight(m) if self._weighted else 1.0
        # The adaptation's error: weighted, and normalised above vn (norm is 1 below it);
        # the switching action's with its own weight wN (= w below the upper side).
        wye = w * ye * norm
        wn = self.switching_weight
        wnye = wye if wn == w else wn * ye * norm
        dk = self._dk
        if self.adapt and vx >= g.freeze_speed and not self.saturated:
            leak, c = self._leak, self._rate * wye
            for k in range(n):
                v = dk[k] * leak + c * x[k]
                b = bound[k]
                dk[k] = b if v > b else (-b if v < -b else v)
            dkr = self.delta_reference_gain * leak + c * kappa
            b = kr_bound
            self.delta_reference_gain = b if dkr > b else (-b if dkr < -b else dkr)
            kn = self.switching_gain * self._switch_leak + self._switch_rate * abs(wnye)
            kn_max = g.switching_gain_max
            self.switching_gain = 0.0 if kn < 0.0 else (kn_max if kn > kn_max else kn)
        else:
            # Not adapting (saturated, slow, or off): the bounds still follow the speed.
            for k in range(n):
                v, b = dk[k], bound[k]
                dk[k] = b if v > b else (-b if v < -b else v)
            v, b = self.delta_reference_gain, kr_bound
            self.delta_reference_gain = b if v > b else (-b if v < -b else v)
        by = self._beta * wye
        K = [k0 + d + by * xk for k0, d, xk in zip(K0, dk, x, strict=True)]
        KR = KR0 + self.delta_reference_gain + by * kappa
        phi = self.switching_gain * ye / (abs(ye) + g.switching_width)
        # 4. Output with amplitude and rate saturation.
        u = _dot(K, x) + KR * kappa + phi
        u, self.saturated = saturate_steering(u, self.u, self._limit, self._max_step)
        # 5. Reference model, exact over the next period: xm ← Φ xm + Γ κref.
        self._xm = _propagate(Phi, Gamma, xm, kappa, n)
        self._K = K
        self.ye, self.reference_gain, self.switching, self.u = ye, KR, phi, u
        self.reference_curvature = kappa
        # The record (x and xm as used this tick: xe = xm − x).
        self.record_row = [*x, *xm, *xe, ye, *K, KR, self.switching_gain, phi, u, *dk,
                           self.delta_reference_gain, self.linear_share, w]
        return u

    def _linear_weight(self, m: Measurement) -> float:
        """w from ρ = ⟨ay⟩/⟨ay,lin⟩: ay = v̇y + vx·rz (v̇y by the last tick's difference),
        ay,lin = (Cf·αf + Cr·αr)/m at the measured slips αf = δ − (vy + lf·rz)/vx and
        αr = (lr·rz − vy)/vx, with the model's own Cf, Cr, m, lf, lr."""
        g, p, vx, vy, r = self.gains, self.params, m.vx, m.vy, m.yaw_rate
        previous, self._vy_prev = self._vy_prev, vy
        if previous is None or vx < 1.0:  # no difference yet, or too slow for slips
            return self.linear_weight
        ay = (vy - previous) / self.period + vx * r
        ay_lin = (self._cf_m * (m.steering - (vy + p.lf * r) / vx) +
                  self._cr_m * (p.lr * r - vy) / vx)
        a = self._share_decay
        self._ay_mean = a * self._ay_mean + (1.0 - a) * ay
        self._ay_lin_mean = lin = a * self._ay_lin_mean + (1.0 - a) * ay_lin
        if abs(lin) < g.linear_share_min_accel:  # too little cornering to judge: keep w
            return self.linear_weight
        rho = self.linear_share = self._ay_mean / lin
        w = (rho - g.linear_share_low) / (g.linear_share_high - g.linear_share_low)
        self.linear_weight = w = 0.0 if w < 0.0 else (1.0 if w > 1.0 else w)
        wn = w
        if self._ceiling > 0 and rho > g.switching_share_falloff:
            wu = (self._ceiling - rho) / (self._ceiling - g.switching_share_falloff)
            wn = 0.0 if wu < 0.0 else (wu if wu < w else w)
        self.switching_weight = wn
        return w

    def _lattice_index(self, vx: float) -> int:
        """The nearest lattice row to ``vx`` (the ends hold beyond the grid)."""
        f = (vx - self._v0) * self._inv_step + 0.5
        i = int(f) if f > 0.0 else 0
        return i if i < self._last else self._last

    def record_shapes(self) -> dict[str, tuple[int, ...]]:
        return dict(self._shapes)

    def record_layout(self) -> RecordLayout:
        """States against the reference model, gains and ‖φN‖ (``emrac.recording``)."""
        return recording.layout(self.n)

    def run_metrics(self, signals: Mapping[str, np.ndarray],
                    trace: Mapping[str, np.ndarray]) -> dict[str, Any]:
        """ηe max, the model-following errors' RMS, ‖φN‖ max, and whether the adapted
        gains stayed within their bounds at the run's speeds."""
        return {**recording.metrics(signals), "gains_within_bounds": self.within_bounds_along(
            trace["vx"], signals["delta_K"], signals["delta_KR"], signals["KN"])}

    def record(self) -> dict:
        row = self.record_row
        return {name: np.array(row[sl]) if self._shapes[name] else row[sl.start]
                for name, sl in record_slices(self._shapes).items()}

    # -- inspection ----------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        """x = [vy, rz, ηe, Δψ, δa] as used at the last tick."""
        return np.array(self._states.x if self._tick is None else self._tick.x)

    @property
    def xm(self) -> np.ndarray:
        """The reference model's state for the next tick."""
        return np.array(self._xm if self._tick is None else self._tick.xm)

    @property
    def delta_gain(self) -> np.ndarray:
        """ΔK = KI − K0(vx), the adapted deviation of the state gains."""
        return np.array(self._dk if self._tick is None else self._tick.delta_gain)

    @property
    def K(self) -> np.ndarray:
        return np.array(self._K if self._tick is None else self._tick.K)

    def bounds_along(self, vx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The element-wise bounds on ΔK (ticks × n) and ΔKR (ticks) at the speeds ``vx``:
        the lattice rows a tick at each speed uses (the same lookup), so the same bounds
        the adaptation clamps to."""
        index = self._lattice_index
        rows = self._bounds[[index(v) for v in np.asarray(vx, dtype=float).ravel().tolist()]]
        return rows[:, :self.n], rows[:, self.n]

    def within_bounds_along(self, vx: np.ndarray, delta_K: np.ndarray, delta_KR: np.ndarray,
                            KN: np.ndarray) -> bool:
        """Whether adapted gains (one row per speed in ``vx``, e.g. a run's trace) stayed
        inside their bounds, and 0 ≤ KN ≤ KN,max."""
        upper, kr_bound = self.bounds_along(np.asarray(vx, dtype=float))
        return bool(np.all(np.abs(delta_K) <= upper + 1e-9)
                    and np.all(np.abs(delta_KR) <= kr_bound + 1e-9)
                    and np.all((KN >= 0) & (self.gains.switching_gain_max + 1e-15 >= KN)))

    def gains_within_bounds(self, vx: float) -> bool:
        """Whether the gains now are inside their bounds at speed ``vx``."""
        return self.within_bounds_along(np.array([vx]), self.delta_gain[None, :],
                                        np.array([self.delta_reference_gain]),
                                        np.array([self.switching_gain]))
