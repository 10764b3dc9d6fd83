"""The closed loop: one control tick every period, the physics stepped in C in between.

Each tick: vehicle state → projection on the track → cross-track error and look-ahead
offset → κref (planner) → steering command (controller) → speed controller → friction
map and tyre softness → ``mj_step(nstep)``. The run ends at the end of an open track, after
the configured laps of a closed one, or early with a status that says why.
"""

from __future__ import annotations

import math
import signal
import struct
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import mujoco
import numpy as np

import tracks
from emrac import LookAheadPlanner, Measurement
from emrac.interface import Controller, check_layout, declared_layout, record_width
from sim.physics.plant import Plant, PlantSettings
from sim.physics.speed_control import SpeedController
from sim.physics.tyres import FrictionMap
from sim.sensing.estimators import STATE, nees_of
from sim.sensing.sensors import Sensors, Truth
from tracks import InputError, TrackProjector

from .controllers import controller_label, make_controller, resolve_spec
from .estimation import make_estimator
from .progress import Progress
from .scenario import Scenario
from .settings import Settings
from .trace import SCALARS, SENSING, Trace

STATUSES = ("finished", "left_road", "spun", "non_finite", "mujoco_warning", "stalled",
            "controller_error", "interrupted", "time_limit")
# A run has spun once the car points across the path (or slides sideways beyond
# simulation.spin_sideslip): control is lost, so the run ends there (status "spun").
SPIN_HEADING = math.pi / 2  # |Δψ| (rad)


@dataclass
class Experiment:
    """Everything a run needs, built and validated from a scenario before it starts: the
    track and its speed profile, the plant, the controller, the planner and the speed
    controller. ``run`` only loops over them."""

    scenario: Scenario
    track: tracks.Centreline
    profile: tracks.SpeedProfile
    plant: Plant
    controller: Controller
    controller_name: str
    planner: LookAheadPlanner
    speed_controller: SpeedController
    projector: TrackProjector
    # The sensors and the estimator between them and the planner: ``sensing`` False (ideal
    # sensors read as the truth, the default) runs without either.
    sensing: bool = False
    estimator: Any = None
    # the estimator's covariance each tick of the last run (float64, row after row), for
    # its NEES: one buffer, appended to in place (a bytes object a tick, joined after the
    # run, cost about 5 µs a tick, most of it in the join's first touch of that memory)
    covariances: bytearray = field(default_factory=bytearray)

    @property
    def settings(self) -> Settings:
        return self.scenario.settings

    @property
    def friction(self) -> FrictionMap:
        return self.settings.friction

    @property
    def laps(self) -> int:
        return self.settings.laps

    @classmethod
    def build(cls, sc: Scenario, track_override: str | None = None,
              controller: str | Controller | None = None) -> Experiment:
        """``controller``: None (the scenario's), a registered name, a ``module:Class`` or
        ``file.py:Class`` spec (a file's path from the working folder), or a controller
        object (anything with ``reset()`` and ``step(measurement)``)."""
        st = sc.settings
        if isinstance(controller, str):
            spec = resolve_spec(controller, Path, "--controller")
            st = replace(st, controller=spec)
            sc = replace(sc, settings=st)
        vehicle = st.nominal_model
        track = tracks.load_track(track_override or st.track.spec,
                                  max_curvature=vehicle.max_curvature,
                                  smoothing=st.track.smoothing, verge=st.track.verge)
        track = tracks.with_heights(track, st.track.hills, st.track.banking)
        if track.has_heights and not st.scene.tyres.uses_plugin:
            raise InputError(sc.source, "a road with elevation or banking needs the plugin "
                             "tyres (mf or linear): contact tyres collide with a flat plane",
                             "tyres.mode")
        if st.laps > 1 and not track.closed:
            raise InputError(sc.source, f"laps = {st.laps} on the open track {track.name!r} "
                             "(open tracks are driven once)", "laps")
        mu_along = np.array([st.friction.min_across(s) for s in track.s])
        profile = tracks.speed_profile(track, st.speed, friction=mu_along)
        plant = Plant(track, PlantSettings(scene=st.scene, wind=st.wind))
        if controller is None or isinstance(controller, str):
            ctrl = make_controller(st)
            name = controller_label(ctrl, st.controller)
        else:
            missing = [m for m in ("reset", "step") if not callable(getattr(controller, m, None))]
            if missing:
                raise InputError("controller", f"{controller!r} is not a controller: it lacks "
                                 f"{' and '.join(m + '()' for m in missing)}")
            ctrl, name = controller, controller_label(controller)
        layout = declared_layout(ctrl)
        if layout is not None:
            shapes = ctrl.record_shapes() if hasattr(ctrl, "record_shapes") else {}
            try:
                check_layout(layout, shapes)
            except ValueError as exc:
                raise InputError("controller", f"{name}'s record_layout: {exc}") from None
        planner = LookAheadPlanner(st.lookahead, vehicle.lr, vehicle.max_curvature,
                                   st.simulation.control_period)
        sensing = not (st.sensors.is_ideal and st.estimator.is_truth)
        estimator = make_estimator(st, plant.car.geometry.wheel_radius) if sensing else None
        return cls(sc, track, profile, plant, ctrl, name, planner, plant.speed_controller(),
                   TrackProjector(track), sensing, estimator)

    def place_at_start(self) -> tuple[float, float, float]:
        """Put the car on the centreline at s = 0, heading along it at the profile's
        speed; returns the pose (x, y, heading)."""
        x, y = (float(c) for c in self.track.position_at(0.0))
        heading = float(self.track.heading_at(0.0))
        height = 0.0 if self.track.elevation is None else float(self.track.elevation[0])
        self.plant.place(x, y, heading, float(self.profile.at(0.0)), height)
        return x, y, heading

    def place_at(self, start: Start) -> tuple[float, float, float]:
        """Put the car ``start.offset`` left of the centreline at ``start.s``, its heading
        ``start.heading_error`` off the path's and its speed ``start.speed_factor`` times
        the profile's there (a Gymnasium episode's start); returns the pose."""
        track, s = self.track, start.s
        x, y = (float(c) for c in track.position_at(s))
        heading = float(track.heading_at(s))
        x -= start.offset * math.sin(heading)
        y += start.offset * math.cos(heading)
        height = 0.0
        if track.elevation is not None:  # on the banked surface beside the path point
            height = float(track.sampler(track.elevation)(s))
            if track.bank is not None:  # + falls to the right: the left side is higher
                height += start.offset * math.tan(float(track.sampler(track.bank)(s)))
        self.plant.place(x, y, heading + start.heading_error,
                         float(self.profile.at(s)) * start.speed_factor, height)
        return x, y, heading + start.heading_error


class Start(NamedTuple):
    """Where a run starts, if not at s = 0 on the centreline at the profile's speed."""

    s: float  # along the track (m)
    offset: float = 0.0  # left of the centreline (m)
    heading_error: float = 0.0  # the car's heading less the path's (rad)
    speed_factor: float = 1.0  # of the profile's speed at s


@dataclass
class RunResult:
    trace: Trace
    status: str
    wall_time: float
    sim_time: float
    distance: float
    experiment: Experiment
    messages: list[str] = field(default_factory=list)  # MuJoCo's warnings
    error: str | None = None  # why a controller_error run ended: the controller and tick
    started: float = 0.0  # when the run started (s since the epoch)


class InterruptFlag:
    """While entered, SIGINT sets ``hit`` instead of raising KeyboardInterrupt: a loop
    checks it and ends cleanly (the run, or a command collecting runs).

    ``shared`` links the processes of a pool: the parent's flag and every worker's (set up
    by ``start_worker``) read and set one shared byte, so that a Ctrl-C that reaches only
    the parent (``kill -INT``) or only a worker still ends every run under way at its next
    tick, and a worker starts no run after it."""

    shared = None  # a multiprocessing RawValue("b"), in a pool's parent and workers

    def __init__(self, shared=None):
        self._hit = False
        self._previous = None
        self._shared, self._outer_shared = shared, None

    @property
    def hit(self) -> bool:
        shared = InterruptFlag.shared
        return self._hit or (shared is not None and bool(shared.value))

    @hit.setter
    def hit(self, value: bool) -> None:
        self._hit = value
        if value and InterruptFlag.shared is not None:
            InterruptFlag.shared.value = 1

    def __enter__(self):
        if self._shared is not None:  # a pool's parent, while the pool runs
            self._outer_shared, InterruptFlag.shared = InterruptFlag.shared, self._shared
        try:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread: no handler, Ctrl-C is the caller's
            self._previous = None
        return self

    def _handle(self, *_):
        self.hit = True

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        if self._shared is not None:
            self._hit = self.hit  # the pool's verdict outlives the pool
            InterruptFlag.shared = self._outer_shared


def shared_interrupt():
    """The byte a pool's processes share for Ctrl-C (``InterruptFlag.shared``), made in the
    parent and handed to each worker by ``start_worker``."""
    import multiprocessing

    return multiprocessing.RawValue("b", 0)


def start_worker(shared) -> None:
    """A pool worker's initializer: Ctrl-C, in it or in the parent, sets the shared byte,
    so a run under way ends at its next tick and ``interrupted_before_start`` says no
    other should begin."""
    InterruptFlag.shared = shared
    signal.signal(signal.SIGINT, lambda *_: setattr(shared, "value", 1))


def interrupted_before_start() -> bool:
    """In a pool worker: whether a Ctrl-C came before this run began (then it is skipped)."""
    return InterruptFlag.shared is not None and bool(InterruptFlag.shared.value)


@dataclass
class LoopEnd:
    """How a tick loop ended: its status, the ticks recorded, the distance driven along
    the track (m), the packed rows, the MuJoCo warnings and the timers' totals (s)."""

    status: str
    ticks: int
    distance: float
    scalar_rows: bytearray
    ctrl_rows: bytearray
    tyre_rows: bytearray | None
    sensing_rows: bytearray | None
    warnings: list[str]
    timers: dict[str, float]


TickLoop = Generator["str | None", "float | None", LoopEnd]


class TickParts(NamedTuple):
    """A tick's parts, built once per run by ``tick_parts``; the loop calls them in turn."""

    observe: Callable[[], bool]
    judge: Callable[[int], str | None]
    decide: Callable[[int], tuple[float, tuple[float, ...]]]
    record: Callable[[int, float, float, tuple[float, ...]], None]
    driven: Callable[[], float]
    # scalars, controller, tyres (None for contact tyres), sensing (None without sensors)
    rows: tuple[bytearray, bytearray, bytearray | None, bytearray | None]


def tick_parts(exp: Experiment, meas: Measurement, controller: Controller | None = None,
               needs_front: bool = True, spent: list[float] | None = None,
               start: Start | None = None) -> TickParts:
    """Place the car at the start and build the parts of a tick, which share its state
    (closure cells: ``observe`` writes them, the others read them, cheaper than passing
    it along):

    - ``observe()`` reads the car's state, projects it on the track (counting laps), takes
      κref from the planner and fills ``meas``; False once the state is not finite;
    - ``judge(k)``: the status tick ``k``'s state ends the run with (left the road, spun,
      finished, stalled), or None while it goes on;
    - ``decide(k)``: the speed controller's torque and each wheel's road friction;
    - ``record(k, command, torque, mu)`` packs the tick's trace row, the controller's
      record row (``controller.record_row``, when given) and the plugin tyres' state into
      ``rows`` (float64 bytes; the tyres' None for contact tyres);
    - ``driven()``: the distance along the track last observed.

    ``needs_front`` False skips the front-axle offset; ``spent`` (projection, planner,
    physics, sensing: s) collects the time of the first two and the last (the sensors
    and the estimator); ``start`` places the car elsewhere (a closed track's laps then
    count from there)."""
    st, track, plant = exp.settings, exp.track, exp.plant
    period = st.simulation.control_period
    geometry = plant.car.geometry
    projector, planner, speed_ctrl = exp.projector, exp.planner, exp.speed_controller
    length, closed = track.length, track.closed
    s_start = 0.0 if start is None else start.s
    total_distance = s_start + length * exp.laps if closed else length
    # Fast scalar lookups on the uniform grids.
    desired_speed = track.sampler(exp.profile.speed)
    desired_curvature = track.sampler(track.curvature)
    wl, wr = track.width_left.tolist(), track.width_right.tolist()
    verge, last, ds = track.verge, track.size - 1, track.spacing
    preview = speed_ctrl.gains.preview
    stall_speed, stall_time = st.simulation.stall_speed, st.simulation.stall_time
    spin_slip = math.tan(st.simulation.spin_sideslip)
    raining = exp.friction.raining
    uniform_mu = (exp.friction.mu,) * 4 if not exp.friction.patches and not raining else None
    # The world's disturbances, each read only where the scenario has it.
    windy, road = exp.plant.windy, exp.plant.road
    set_wind, wetness = exp.plant.set_wind, exp.friction.wetness
    road_heading = track.heading.tolist() if windy else []
    half_track, lf, lr = 0.5 * geometry.track_width, geometry.lf, geometry.lr
    # On a road with heights the lateral offset is measured across its surface: the CG's
    # offset from the path point along the banked road's lateral direction.
    raised = track.has_heights
    if raised:
        road_z = track.sampler(track.elevation)
        bank_cos, bank_sin = track.sampler(np.cos(track.bank)), track.sampler(np.sin(track.bank))
        secant = (1.0 / np.cos(track.bank)).tolist()  # planar → across the surface, by chord
    # Each tick's rows are packed as float64 bytes (0.15 µs; a numpy row assignment costs
    # 0.6): keeping per-tick tuples of float objects instead cost about 3 µs a tick in
    # allocation and cache misses.
    scalar_rows, ctrl_rows, tyre_rows = bytearray(), bytearray(), bytearray()
    tyre_view = plant.tyres.recorded_view()
    pack_scalars = struct.Struct(f"{len(SCALARS)}d").pack
    shapes = controller.record_shapes() if controller is not None else {}
    pack_ctrl = struct.Struct(f"{record_width(shapes)}d").pack if shapes else None
    # Bound methods and locals: the loop runs 100 times a simulated second, and attribute
    # lookups are a measurable share of its own cost. The compiled walks from the hint
    # each fall back (on None: nothing near the hint) to a search from further away.
    read_state = plant.read_state
    project_near, project_far = projector.project_near, projector.project_far
    offset_near, offset_far = projector.offset_near, projector.offset_far
    lookahead, reference_curvature = planner.distance_ahead_of_cg, planner.curvature
    along_body, lookahead_point = planner.along_body, planner.point
    speed_step, friction_at = speed_ctrl.step, exp.friction.at
    isfinite, cos, sin = math.isfinite, math.cos, math.sin
    timing, clock = spent is not None, time.perf_counter

    x0, y0, heading0 = exp.place_at_start() if start is None else exp.place_at(start)
    speed_ctrl.reset()
    planner.reset()
    hint = hint_la = projector.nearest_index(x0, y0, heading0)
    laps_done, s_prev, slow_since = 0, s_start, None
    # The tick's state.
    px = py = pz = yaw = roll = pitch = vx = vy = yaw_rate = steering = lateral_accel = 0.0
    s = distance = offset = dpsi = cross_track = eta_la = kappa_des = kappa_ref = 0.0
    v_des = 0.0

    def observe() -> bool:
        nonlocal px, py, pz, yaw, roll, pitch, vx, vy, yaw_rate, steering, lateral_accel, \
            s, distance, offset, dpsi, cross_track, eta_la, kappa_des, kappa_ref, hint, \
            hint_la, laps_done, s_prev
        (px, py, pz, yaw, roll, pitch, vx, vy, yaw_rate, steering, lateral_accel,
         _) = read_state()
        if not isfinite(px + py + vx + yaw_rate):  # any inf or nan makes the sum one
            return False
        if timing:
            t0 = clock()
        s, offset, dpsi, hint = project_near(px, py, yaw, hint) or project_far(px, py, yaw)
        if raised:
            offset = offset * bank_cos(s) + (pz - road_z(s)) * bank_sin(s)
        if closed and s < s_prev - 0.5 * length:
            laps_done += 1
        elif closed and s > s_prev + 0.5 * length:
            laps_done -= 1
        s_prev = s
        distance = laps_done * length + s
        cos_yaw, sin_yaw = cos(yaw), sin(yaw)
        # ηxt along the car's lateral axis: −d / cos Δψ on the path's local tangent
        # (within 0.2 mm of the exact line intersection on Brands Hatch, and cheaper).
        if -0.3 < dpsi < 0.3 and -2.0 < offset < 2.0:
            cross_track = -offset / cos(dpsi)
        else:
            cross_track, _ = offset_near(px, py, yaw, hint) or offset_far(px, py, yaw, hint)
        xi = lookahead(vx)
        if along_body:
            ax, ay, la_yaw = px + xi * cos_yaw, py + xi * sin_yaw, yaw
        else:  # lookahead.direction: along the CG's or the rear axle's velocity
            ax, ay, la_yaw = lookahead_point(px, py, yaw, vx, vy, yaw_rate, xi)
        eta_la, hint_la = offset_near(ax, ay, la_yaw, hint_la) or \
            offset_far(ax, ay, la_yaw, hint_la)
        if raised:  # the look-ahead offset across the banked surface there too
            eta_la *= secant[hint_la]
        if needs_front:
            fx, fy = px + lf * cos_yaw, py + lf * sin_yaw
            meas.front_axle_offset, _ = offset_near(fx, fy, yaw, hint) or \
                offset_far(fx, fy, yaw, hint)
        if timing:
            t1 = clock()
            spent[0] += t1 - t0
        kappa_ref = reference_curvature(eta_la, vx, xi)
        if timing:
            spent[1] += clock() - t1
        kappa_des = desired_curvature(s)
        meas.vx, meas.vy, meas.yaw_rate, meas.steering = vx, vy, yaw_rate, steering
        meas.reference_curvature, meas.lookahead_offset = kappa_ref, eta_la
        meas.lookahead_distance, meas.heading_error = lr + xi, dpsi
        meas.path_curvature, meas.cross_track_error = kappa_des, cross_track
        return True

    # With sensors: the truth is projected for the judge and the trace, the estimate (or
    # the truth, estimator.mode truth) for the planner and the controller.
    sensing_rows: bytearray | None = None
    if exp.sensing:
        sensing_rows = bytearray()
        sensors = Sensors(st.sensors.figures(), period, st.seed, geometry.wheel_radius)
        estimator = exp.estimator
        pack_sensing = struct.Struct(f"{len(SENSING)}d").pack
        sample, truth = sensors.sample, Truth()
        qacc = memoryview(plant.data.qacc)
        dof = int(plant.model.joint("chassis").dofadr[0])
        readings_now = sensors.readings  # the suite writes each tick's into this one
        est_step = estimator.step if estimator is not None else None
        n_state = len(STATE)
        with_nees = estimator is not None and hasattr(estimator, "covariance") and \
            len(getattr(estimator, "state", ())) == n_state and \
            np.shape(estimator.covariance) == (n_state, n_state)
        # The EKF's own covariance is appended as it lies in memory; a user's estimator's
        # (any layout or dtype) as float64 rows.
        raw_covariance = with_nees and isinstance(estimator.covariance, np.ndarray) and \
            estimator.covariance.dtype == np.float64 and estimator.covariance.flags.c_contiguous
        covariances = exp.covariances
        covariances.clear()
    tick = 0
    est = (0.0,) * 6
    hint_est = hint
    true_ax = 0.0

    def observe_sensed() -> bool:
        nonlocal px, py, pz, yaw, roll, pitch, vx, vy, yaw_rate, steering, lateral_accel, \
            s, distance, offset, dpsi, cross_track, eta_la, kappa_des, kappa_ref, hint, \
            hint_la, laps_done, s_prev, tick, est, hint_est, true_ax
        (px, py, pz, yaw, roll, pitch, vx, vy, yaw_rate, steering, lateral_accel,
         wheels) = read_state()
        if not isfinite(px + py + vx + yaw_rate):
            return False
        if timing:
            t0 = clock()
        s, offset, dpsi, hint = project_near(px, py, yaw, hint) or project_far(px, py, yaw)
        if raised:
            offset = offset * bank_cos(s) + (pz - road_z(s)) * bank_sin(s)
        if closed and s < s_prev - 0.5 * length:
            laps_done += 1
        elif closed and s > s_prev + 0.5 * length:
            laps_done -= 1
        s_prev = s
        distance = laps_done * length + s
        if -0.3 < dpsi < 0.3 and -2.0 < offset < 2.0:
            cross_track = -offset / cos(dpsi)
        else:
            cross_track, _ = offset_near(px, py, yaw, hint) or offset_far(px, py, yaw, hint)
        # the sensors sample the truth; the estimator turns their readings into a state
        cos_yaw, sin_yaw = cos(yaw), sin(yaw)
        true_ax = cos_yaw * qacc[dof] + sin_yaw * qacc[dof + 1]
        truth.x, truth.y, truth.yaw, truth.vx, truth.vy = px, py, yaw, vx, vy
        truth.yaw_rate, truth.ax, truth.ay = yaw_rate, true_ax, lateral_accel
        truth.steering, truth.wheel_speeds = steering, wheels
        if timing:
            ts = clock()
        if tick == 0:
            sensors.start(truth)
        readings = sample(tick, truth)
        if est_step is None:
            est = (vx, vy, yaw_rate, px, py, yaw)
            delta = steering
        else:
            if tick == 0:
                estimator.reset(readings)
            est = est_step(readings)
            delta = readings.steering
        if timing:
            ts = clock() - ts
            spent[3] += ts
            t0 += ts  # the projections' time leaves the sensing out
        tick += 1
        evx, evy, er, ex, ey, eyaw = est
        se, off_e, dpsi_e, hint_est = project_near(ex, ey, eyaw, hint_est) or \
            project_far(ex, ey, eyaw)
        if raised:
            off_e = off_e * bank_cos(se) + (pz - road_z(se)) * bank_sin(se)
        if -0.3 < dpsi_e < 0.3 and -2.0 < off_e < 2.0:
            cross_e = -off_e / cos(dpsi_e)
        else:
            cross_e, _ = offset_near(ex, ey, eyaw, hint_est) or \
                offset_far(ex, ey, eyaw, hint_est)
        cos_e, sin_e = cos(eyaw), sin(eyaw)
        xi = lookahead(evx)
        if along_body:
            ax, ay, la_yaw = ex + xi * cos_e, ey + xi * sin_e, eyaw
        else:
            ax, ay, la_yaw = lookahead_point(ex, ey, eyaw, evx, evy, er, xi)
        eta_la, hint_la = offset_near(ax, ay, la_yaw, hint_la) or \
            offset_far(ax, ay, la_yaw, hint_la)
        if raised:
            eta_la *= secant[hint_la]
        if needs_front:
            fx, fy = ex + lf * cos_e, ey + lf * sin_e
            meas.front_axle_offset, _ = offset_near(fx, fy, eyaw, hint_est) or \
                offset_far(fx, fy, eyaw, hint_est)
        if timing:
            t1 = clock()
            spent[0] += t1 - t0
        kappa_ref = reference_curvature(eta_la, evx, xi)
        if timing:
            spent[1] += clock() - t1
        kappa_des = desired_curvature(s)
        meas.vx, meas.vy, meas.yaw_rate, meas.steering = evx, evy, er, delta
        meas.reference_curvature, meas.lookahead_offset = kappa_ref, eta_la
        meas.lookahead_distance, meas.heading_error = lr + xi, dpsi_e
        meas.path_curvature, meas.cross_track_error = desired_curvature(se), cross_e
        return True

    def record_sensing() -> None:
        nonlocal sensing_rows, covariances
        bias = sensors.gyro_bias
        if est_step is None:
            bias_est = bias
        else:
            state = getattr(estimator, "state", None)
            bias_est = float(state[6]) if state is not None and len(state) > 6 else math.nan
            if with_nees:  # the NEES is computed from these after the run, all at once
                if raw_covariance:  # bytearray's extend, in place
                    covariances += memoryview(estimator.covariance)
                else:
                    covariances += np.ascontiguousarray(estimator.covariance,
                                                        dtype=np.float64).tobytes()
        r = readings_now  # Sensors.row's columns, without its call and tuple
        sensing_rows += pack_sensing(r.yaw_rate, r.ax, r.ay, r.x, r.y, r.yaw, *r.wheel_speeds,
                                     r.steering, true_ax, *truth.wheel_speeds, bias, *est,
                                     bias_est, math.nan)

    def judge(k: int) -> str | None:
        nonlocal slow_since
        i = int(s / ds)
        if i > last:
            i = last
        if offset > wl[i] + verge or -offset > wr[i] + verge:
            return "left_road"
        if dpsi > SPIN_HEADING or dpsi < -SPIN_HEADING or \
                abs(vy) > spin_slip * (vx if vx > 1.0 else 1.0):
            return "spun"
        if distance >= total_distance:
            return "finished"
        if vx < stall_speed:
            slow_since = (k + 1) * period if slow_since is None else slow_since
            if (k + 1) * period - slow_since >= stall_time:
                return "stalled"
        else:
            slow_since = None
        return None

    def decide(k: int) -> tuple[float, tuple[float, ...]]:
        nonlocal v_des
        v_des = desired_speed(s)
        v_ahead = desired_speed(s + (vx if vx > 1.0 else 1.0) * preview)
        torque = speed_step(vx, v_des, v_ahead, period)
        if windy or road is not None:
            i = int(s / ds)
            i = last if i > last else i
            if windy:
                set_wind(s, road_heading[i])
            if road is not None:
                road.at_track(s, offset, dpsi, kappa_des)
        if uniform_mu:
            return torque, uniform_mu
        mu = (friction_at(s + lf, offset + half_track),
              friction_at(s + lf, offset - half_track),
              friction_at(s - lr, offset + half_track),
              friction_at(s - lr, offset - half_track))
        if raining:
            wet = wetness(k * period)
            mu = (mu[0] * wet, mu[1] * wet, mu[2] * wet, mu[3] * wet)
        return torque, mu

    def record(k: int, command: float, torque: float, mu: tuple[float, ...]) -> None:
        nonlocal scalar_rows, ctrl_rows, tyre_rows
        scalar_rows += pack_scalars(
            k * period, distance, px, py, pz, yaw, roll, pitch, vx, vy, yaw_rate,
            kappa_des, kappa_ref, yaw_rate / vx if vx > 0.5 else 0.0, command,
            steering, cross_track, offset, dpsi, eta_la, v_des, lateral_accel, torque,
            mu[0], mu[1], mu[2], mu[3])
        if pack_ctrl is not None:
            ctrl_rows += pack_ctrl(*controller.record_row)
        if tyre_view is not None:
            tyre_rows += tyre_view.tobytes()
        if sensing_rows is not None:
            record_sensing()

    def driven() -> float:
        return distance

    if sensing_rows is not None:
        observe = observe_sensed
    return TickParts(observe, judge, decide, record, driven,
                     (scalar_rows, ctrl_rows, tyre_rows if tyre_view is not None else None,
                      sensing_rows))


def _timed(advance: Callable[..., None], spent: list[float]) -> Callable[..., None]:
    """``advance`` adding its wall time to ``spent[2]``."""
    clock = time.perf_counter

    def timed_advance(steering: float, torque: float, mu: tuple[float, ...],
                      nstep: int) -> None:
        t0 = clock()
        advance(steering, torque, mu, nstep)
        spent[2] += clock() - t0

    return timed_advance


def tick_loop(exp: Experiment, meas: Measurement, record: Controller | None = None,
              max_ticks: int | None = None, timing: bool = False,
              interrupt: InterruptFlag | None = None, progress: bool = False,
              needs_front: bool = True, start: Start | None = None,
              expose: Callable[[TickParts], None] | None = None) -> TickLoop:
    """The closed loop as a generator, one control tick per resume.

    Each tick it fills ``meas``, then yields the status the tick's state will end the run
    with (None while it goes on); it is sent the steering command (rad) for the tick, or
    None when the controller failed (status ``controller_error``). It then records the
    tick (``record.record_row`` for the controller's columns, when given), ends the run if
    the yielded status said so, and steps the physics. It returns a ``LoopEnd``. The car
    is placed at the start when the generator starts; ``needs_front`` False skips the
    front-axle offset (a controller that never reads it); ``start`` places it elsewhere.
    The tick's parts are built then too (``tick_parts``): the loop only calls them in
    turn, and ``expose`` is handed them (the Gymnasium environment reads ``driven``)."""
    st = exp.settings
    period, nstep = st.simulation.control_period, st.simulation.steps_per_tick
    limit = st.simulation.time_limit or (2.0 * exp.profile.duration * exp.laps + 30.0)
    ticks = int(math.ceil(limit / period)) + 1
    if max_ticks is not None:
        ticks = min(ticks, max_ticks)
    out_of_time = "time_limit" if max_ticks is None else None  # the last tick's status
    # projection, planner, physics, sensors and estimator (s)
    spent = [0.0, 0.0, 0.0, 0.0] if timing else None
    parts = tick_parts(exp, meas, record, needs_front, spent, start)
    if expose is not None:
        expose(parts)
    observe, judge, decide, keep, driven, rows = parts
    advance = exp.plant.advance if spent is None else _timed(exp.plant.advance, spent)
    track = exp.track
    prog = Progress(track.length * exp.laps if track.closed else track.length, progress)
    show_progress = prog.enabled
    warnings: list[str] = []
    mujoco.set_mju_user_warning(warnings.append)
    status = "finished"
    k = 0
    try:
        while k < ticks:
            if not observe():
                status = "non_finite"
                break
            # End conditions, judged on this tick's state: said now (a Gymnasium step
            # returns them with the observation), applied once the tick is recorded.
            ending = judge(k)
            command = yield ending or (out_of_time if k + 1 >= ticks else None)
            if command is None:
                status = "controller_error"
                break
            torque, mu = decide(k)
            keep(k, command, torque, mu)
            k += 1
            if ending is not None:
                status = ending
                break
            if interrupt is not None and interrupt.hit:
                status = "interrupted"
                break
            advance(command, torque, mu, nstep)
            if warnings:
                status = "mujoco_warning"
                break
            if show_progress:
                prog.update(driven())
        else:
            if max_ticks is None:
                status = "time_limit"  # simulation.time_limit passed before the finish
    finally:
        mujoco.set_mju_user_warning(None)
        prog.close()
    projection, planner, physics, sensing = spent or (0.0, 0.0, 0.0, 0.0)
    return LoopEnd(status, k, max(driven(), 0.0), *rows, warnings,
                   {"projection": projection, "planner": planner, "physics": physics,
                    "sensing": sensing})


def as_they_finish(futures, interrupt: InterruptFlag):
    """Futures of a process pool as they complete; once ``interrupt`` is hit the ones not
    yet started are cancelled and skipped (those under way still come: their runs end as
    interrupted)."""
    from concurrent.futures import as_completed

    for future in as_completed(futures):
        if interrupt.hit:
            for other in futures:
                other.cancel()
        if not future.cancelled():
            yield future


def run(exp: Experiment, progress: bool = False, max_ticks: int | None = None,
        timers: dict | None = None, on_start: Callable[[], None] | None = None) -> RunResult:
    """Drive the experiment's car around its track with its controller. ``timers`` (a
    dict) collects the wall time spent in projection, planner, controller and physics, for
    the benchmark; ``on_start`` is called once Ctrl-C ends the run cleanly, just before
    the first tick. A controller that raises, or returns something other than a finite
    number, ends the run with status ``controller_error`` and a message naming the tick."""
    controller = exp.controller
    controller.reset()
    shapes = controller.record_shapes() if hasattr(controller, "record_shapes") else {}
    meas = Measurement()
    timing = timers is not None
    clock = time.perf_counter
    t_ctrl = 0.0
    step = controller.step
    isfinite = math.isfinite
    failure = None
    k = 0
    started = time.time()
    with InterruptFlag() as interrupt:
        if on_start is not None:
            on_start()
        wall0 = clock()
        loop = tick_loop(exp, meas, controller if shapes else None, max_ticks, timing,
                         interrupt, progress,
                         bool(getattr(controller, "needs_front_axle", True)))
        try:
            next(loop)
            while True:
                if timing:
                    t0 = clock()
                try:
                    command = step(meas)
                except Exception as exc:  # the user's code: any error ends the run cleanly
                    failure, command = _describe_error(exc), None
                else:
                    try:
                        number = isfinite(command)
                    except TypeError:  # not a number at all
                        number = False
                    if not number:
                        failure = f"returned {command!r}, not a finite number"
                        command = None
                if timing:
                    t_ctrl += clock() - t0
                loop.send(command)
                k += 1
        except StopIteration as stop:
            end: LoopEnd = stop.value
        wall = clock() - wall0
    period = exp.settings.simulation.control_period
    trace = Trace.from_buffers(end.scalar_rows, end.ctrl_rows, shapes, end.tyre_rows,
                               end.sensing_rows)
    if trace.sensing is not None and \
            len(exp.covariances) == trace.ticks * len(STATE) ** 2 * 8:
        trace.sensing[:, SENSING.index("nees")] = nees_of(trace, exp.covariances)
    trace.meta = {"scenario": exp.scenario.name, "track": exp.track.name,
                  "controller": exp.controller_name, "control_period": period}
    if timers is not None:
        timers.update(end.timers, controller=t_ctrl, wall=wall, ticks=end.ticks)
    error = None
    if end.status == "controller_error":
        error = f"controller {exp.controller_name!r} {failure} at tick {k} " \
            f"(t = {k * period:.2f} s)"
    return RunResult(trace, end.status, wall, end.ticks * period, end.distance, exp,
                     end.warnings[:5], error, started)


def _describe_error(exc: Exception) -> str:
    text = " ".join(str(exc).split())[:200]
    return f"raised {type(exc).__name__}" + (f": {text}" if text else "")
