"""Tyre friction: per-wheel friction μ from a friction map, and the `scheduled` softness
that gives the MuJoCo car real, linear-range tyre slip.

Why scheduling: a MuJoCo friction row is a first-order constraint, aref = −b·v with
b = 2/(dmax·T) set by the friction time constant T. In steady cornering the lateral slip
velocity v = α·vx settles where the row's force F = b·v/R (R the row's regulariser), so
the axle cornering stiffness is Cα = F/α ∝ vx/(T·R). With the default T fixed, Cα grows
with speed and is 5–15× a real tyre's: the car barely slips. Scheduling T = k·max(vx, v0)
makes Cα constant, and k follows from the target Cα and R of the compiled car (VEHICLE.md).
μ leaves the linear range alone and sets the ceiling μ·Fz.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from .scene import WHEELS

# Ratio of the measured to the single-row prediction of Cα for MuJoCo's elliptic-cone
# Newton solver (the friction rows are solved jointly with the normal row, so the
# one-row formula overestimates the force). Measured by `emrac-sim identify` on the car
# and checked on a heavier variant in tests/test_vehicle.py.
SOLVER_FACTOR = 0.2
SCHEDULE_MIN_SPEED = 3.0


@dataclass(frozen=True)
class FrictionPatch:
    """μ over s ∈ [s_start, s_end) (m) and lateral offset ∈ [lateral_min, lateral_max]
    (m from the centreline, positive left)."""

    s_start: float
    s_end: float
    mu: float
    lateral_min: float = -1e9
    lateral_max: float = 1e9


@dataclass(frozen=True)
class FrictionMap:
    """Road friction: ``mu`` everywhere except in the patches (the last matching wins)."""

    mu: float = 1.0
    patches: tuple[FrictionPatch, ...] = field(default_factory=tuple)

    def at(self, s: float, lateral: float) -> float:
        mu = self.mu
        for p in self.patches:
            if p.s_start <= s < p.s_end and p.lateral_min <= lateral <= p.lateral_max:
                mu = p.mu
        return mu

    def min_across(self, s: float) -> float:
        """The lowest μ anywhere across the road at ``s`` (what a speed profile must
        respect there)."""
        return min([self.mu] + [p.mu for p in self.patches if p.s_start <= s < p.s_end])


@dataclass(frozen=True)
class TyreSettings:
    """``mode`` "scheduled" (real slip at the target axle cornering stiffnesses, N/rad)
    or "contact" (plain MuJoCo contacts: the near-no-slip reference)."""

    mode: str = "scheduled"
    cornering_stiffness_front: float = 150e3
    cornering_stiffness_rear: float = 180e3


class TyreModel:
    """Sets each tyre–ground pair's friction and softness once per control tick."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, settings: TyreSettings):
        self.model, self.settings = model, settings
        self.pairs = np.array([model.pair(f"tyre_{w}_floor").id for w in WHEELS])
        # k per wheel (fl, fr, rl, rr), plain floats for the tick's four writes.
        self.gain: list[float] | None = (self._calibrate(model, data).tolist()
                                         if settings.mode == "scheduled" else None)
        self._mu: tuple | None = None  # the μ last written, to skip unchanged ticks
        if self.gain is not None:
            model.pair_solreffriction[self.pairs, 1] = 1.0
        # Contiguous pair ids: one strided view holds all four time constants.
        assert np.array_equal(self.pairs, np.arange(self.pairs[0], self.pairs[0] + 4))
        self._timeconst = model.pair_solreffriction[self.pairs[0]:self.pairs[0] + 4, 0]

    def _calibrate(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """k per wheel (s²/m) from the compiled car's own friction regularisers R, read at
        static load: Cα_wheel = SOLVER_FACTOR · 2 / (dmax · k · R)."""
        probe = mujoco.MjData(model)
        probe.qpos[:] = data.qpos
        probe.qvel[:] = 0.0
        mujoco.mj_step(model, probe, nstep=300)  # settle onto the springs
        regulariser = np.zeros(4)
        geom_ids = [model.geom(f"tyre_{w}").id for w in WHEELS]
        for c in range(probe.ncon):
            con = probe.contact[c]
            for k, g in enumerate(geom_ids):
                if g in (con.geom[0], con.geom[1]):
                    regulariser[k] = probe.efc_R[con.efc_address + 1]
        if np.any(regulariser <= 0):
            raise RuntimeError("a tyre is not on the ground at rest: cannot calibrate")
        dmax = model.pair_solimp[self.pairs, 1]
        per_wheel = 0.5 * np.array([self.settings.cornering_stiffness_front] * 2
                                   + [self.settings.cornering_stiffness_rear] * 2)
        return SOLVER_FACTOR * 2.0 / (dmax * regulariser * per_wheel)

    def scale_gains(self, front: float, rear: float) -> None:
        """Multiply the front and rear softness gains k (a calibration step)."""
        fl, fr, rl, rr = self.gain
        self.gain = [fl * front, fr * front, rl * rear, rr * rear]

    def update(self, vx: float, mu: tuple[float, float, float, float]) -> None:
        m = self.model
        if self.gain is not None:
            # Four scalar writes: cheaper in the loop than one numpy ufunc call.
            v, g, tc = max(vx, SCHEDULE_MIN_SPEED), self.gain, self._timeconst
            tc[0], tc[1], tc[2], tc[3] = g[0] * v, g[1] * v, g[2] * v, g[3] * v
        if mu == self._mu:
            return
        for k, pair in enumerate(self.pairs):
            m.pair_friction[pair, 0] = m.pair_friction[pair, 1] = mu[k]
        self._mu = tuple(mu)
