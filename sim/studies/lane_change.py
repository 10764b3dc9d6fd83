"""The ISO 3888 lane change (``emrac-sim lane-change``): a controller drives the standard's
track at a set entry speed, the throttle released at section 1's entry, and each gate is
judged on the car's body (its footprint from the MJCF model); the highest entry speed
passed without a cone, per controller.

The scenario's plant, nominal model and controller settings hold (``--set`` changes them);
its track and speed profile are replaced by the lane change's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

import tracks
from emrac import LookAheadPlanner
from sim.experiment.closed_loop import Experiment, RunResult, run
from sim.experiment.controllers import controller_label, make_controller, resolve_spec
from sim.experiment.scenario import Scenario
from sim.physics.plant import Plant, PlantSettings
from sim.physics.speed_control import SpeedController
from tracks import InputError, TrackProjector
from tracks.lane_change import GateResult, LaneChange, body_inset, centreline, judge, layout

RELEASED = 0.0  # the profile's desired speed where the throttle is released
ENDS_PASSING = ("finished", "stalled", "time_limit")  # how a run that passed may end


class ReleasedThrottle(SpeedController):
    """The speed controller holding the entry speed, and no torque at all (neither drive nor
    brake: the throttle released) where the profile asks for ``RELEASED``."""

    def step(self, speed: float, desired: float, desired_ahead: float, dt: float) -> float:
        if desired <= RELEASED:
            return 0.0
        return super().step(speed, desired, desired, dt)  # a constant speed: no preview


@dataclass(frozen=True)
class LaneChangeRun:
    controller: str
    speed: float  # entry speed (m/s)
    status: str
    gates: tuple[GateResult, ...]
    completed: bool  # the body's rear got past the last gate
    x: np.ndarray
    y: np.ndarray

    @property
    def passed(self) -> bool:
        """Every gate passed by a car that got through them all (one that rolled to a stop
        after them, released at a low speed, has passed too)."""
        return self.completed and self.status in ENDS_PASSING and \
            all(g.passed for g in self.gates)

    @property
    def first_cone_struck(self) -> str | None:
        """'section N, left|right' of the first gate struck, or why the run ended."""
        for g in self.gates:
            if not g.passed:
                return f"section {g.section}, {g.first_cone_struck}"
        return None if self.completed else self.status


def car_layout(sc: Scenario, standard: str) -> tuple[LaneChange, tuple[float, ...]]:
    """The standard's layout for the scenario's car, and the car's footprint."""
    plant = Plant(None, PlantSettings(scene=sc.settings.scene))
    footprint = plant.car.footprint()
    return layout(standard, footprint[3] - footprint[2]), footprint


def build(sc: Scenario, lc: LaneChange, controller: str, speed: float) -> Experiment:
    """The scenario's car and ``controller`` on the lane change at entry ``speed``."""
    spec = resolve_spec(controller, str, "--controllers")
    time_limit = 3.0 * (lc.length + 100.0) / speed + 10.0
    st = replace(sc.settings, controller=spec,
                 simulation=replace(sc.settings.simulation, time_limit=time_limit))
    sc = replace(sc, settings=st)
    footprint = Plant(None, PlantSettings(scene=st.scene)).car.footprint()
    track = centreline(lc, inset=body_inset(lc, footprint))
    entry = np.interp(0.0, track.x, track.s)  # section 1 starts at x = 0
    desired = np.where(track.s < entry, speed, RELEASED)
    profile = tracks.SpeedProfile(track.s, desired, False, track.length, math.inf)
    plant = Plant(track, PlantSettings(scene=st.scene))
    ctrl = make_controller(st)
    vehicle = st.nominal_model
    planner = LookAheadPlanner(st.lookahead, vehicle.lr, vehicle.max_curvature,
                               st.simulation.control_period)
    g = plant.car.geometry
    speed_ctrl = ReleasedThrottle(g.mass, g.wheel_radius, plant.rolling_torque,
                                  plant.settings.drag_area)
    # The car starts on the run-up at the entry speed (place_at_start uses profile.at(0)).
    return Experiment(sc, track, profile, plant, ctrl, controller_label(ctrl, spec), planner,
                      speed_ctrl, TrackProjector(track))


def drive(sc: Scenario, lc: LaneChange, footprint: tuple[float, ...], controller: str,
          speed: float) -> tuple[LaneChangeRun, RunResult]:
    result = run(build(sc, lc, controller, speed))
    tr = result.trace
    x, y, yaw = (np.asarray(tr[k]) for k in ("x", "y", "yaw"))
    gates = tuple(judge(lc, x, y, yaw, footprint))
    completed = bool(len(x)) and float(x.max()) + footprint[0] > lc.gates[-1].end
    return LaneChangeRun(result.experiment.controller_name, speed, result.status, gates,
                         completed, x, y), result


def speeds(text: str) -> list[float]:
    """START:STOP:STEP (m/s, STOP included) as a list."""
    parts = text.split(":")
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise InputError("--speeds", f"expected START:STOP:STEP in m/s, got {text!r}") from None
    if not (0 < start <= stop <= 80 and step > 0) or (stop - start) / step > 1000:
        raise InputError("--speeds", "expected 0 < START ≤ STOP ≤ 80 m/s and a STEP > 0 "
                         f"of at most 1000 steps, got {text!r}")
    count = int(math.floor((stop - start) / step + 1e-9)) + 1
    return [round(start + i * step, 9) for i in range(count)]


@dataclass(frozen=True)
class Highest:
    controller: str
    highest_passed_mps: float | None
    first_cone_struck_above: str | None  # at the first speed above it that failed
    failed_at_mps: float | None
    best: LaneChangeRun | None  # the run at the highest speed passed


def highest_passed(sc: Scenario, lc: LaneChange, footprint: tuple[float, ...],
                   controller: str, entry_speeds: list[float]) -> Highest:
    """Entry speeds in increasing order until the first that strikes a cone (or ends the
    run early): the highest passed before it. A speed too low to coast through the gates
    once the throttle is released (stalled, no cone struck) says nothing: the next is
    tried."""
    best = None
    for v in entry_speeds:
        attempt, _ = drive(sc, lc, footprint, controller, v)
        if attempt.status == "stalled" and all(g.passed for g in attempt.gates) \
                and not attempt.completed:
            continue
        if not attempt.passed:
            return Highest(attempt.controller, best.speed if best else None,
                           attempt.first_cone_struck, v, best)
        best = attempt
    name = best.controller if best else controller
    return Highest(name, best.speed if best else None, None, None, best)
