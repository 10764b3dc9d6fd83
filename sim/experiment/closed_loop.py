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

import mujoco
import numpy as np

import tracks
from emrac import LookAheadPlanner, Measurement
from emrac.interface import Controller, record_width
from sim.physics.plant import Plant, PlantSettings
from sim.physics.speed_control import SpeedController
from sim.physics.tyres import FrictionMap
from tracks import InputError, TrackProjector

from .controllers import controller_label, make_controller, resolve_spec
from .progress import Progress
from .scenario import Scenario
from .settings import Settings
from .trace import SCALARS, Trace

STATUSES = ("finished", "left_road", "spun", "non_finite", "mujoco_warning", "stalled",
            "controller_error", "interrupted", "time_limit")
# A run has spun once the car points across the path or slides sideways beyond this
# body side-slip: control is lost, so the run ends there (status "spun").
SPIN_HEADING = math.pi / 2  # |Δψ| (rad)
SPIN_SIDESLIP = math.radians(20.0)  # |β| = |atan(vy/vx)| (rad)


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
        plant = Plant(track, PlantSettings(scene=st.scene))
        if controller is None or isinstance(controller, str):
            ctrl = make_controller(st)
            name = controller_label(ctrl, st.controller)
        else:
            missing = [m for m in ("reset", "step") if not callable(getattr(controller, m, None))]
            if missing:
                raise InputError("controller", f"{controller!r} is not a controller: it lacks "
                                 f"{' and '.join(m + '()' for m in missing)}")
            ctrl, name = controller, controller_label(controller)
        planner = LookAheadPlanner(st.lookahead, vehicle.lr, vehicle.max_curvature)
        return cls(sc, track, profile, plant, ctrl, name, planner, plant.speed_controller(),
                   TrackProjector(track))

    def place_at_start(self) -> tuple[float, float, float]:
        """Put the car on the centreline at s = 0, heading along it at the profile's
        speed; returns the pose (x, y, heading)."""
        x, y = (float(c) for c in self.track.position_at(0.0))
        heading = float(self.track.heading_at(0.0))
        height = 0.0 if self.track.elevation is None else float(self.track.elevation[0])
        self.plant.place(x, y, heading, float(self.profile.at(0.0)), height)
        return x, y, heading


@dataclass
class RunResult:
    trace: Trace
    status: str
    wall_time: float
    sim_time: float
    distance: float
    experiment: Experiment
    gains_within_bounds: bool = True
    messages: list[str] = field(default_factory=list)  # MuJoCo's warnings
    error: str | None = None  # why a controller_error run ended: the controller and tick
    started: float = 0.0  # when the run started (s since the epoch)


class InterruptFlag:
    """While entered, SIGINT sets ``hit`` instead of raising KeyboardInterrupt: a loop
    checks it and ends cleanly (the run, or a command collecting runs)."""

    def __init__(self):
        self.hit = False
        self._previous = None

    def __enter__(self):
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
    warnings: list[str]
    timers: dict[str, float]


TickLoop = Generator["str | None", "float | None", LoopEnd]


def tick_loop(exp: Experiment, meas: Measurement, record: Controller | None = None,
              max_ticks: int | None = None, timing: bool = False,
              interrupt: InterruptFlag | None = None, progress: bool = False,
              needs_front: bool = True) -> TickLoop:
    """The closed loop as a generator, one control tick per resume.

    Each tick it fills ``meas``, then yields the status the tick's state will end the run
    with (None while it goes on); it is sent the steering command (rad) for the tick, or
    None when the controller failed (status ``controller_error``). It then records the
    tick (``record.record_row`` for the controller's columns, when given), ends the run if
    the yielded status said so, and steps the physics. It returns a ``LoopEnd``. The car
    is placed at the start when the generator starts; ``needs_front`` False skips the
    front-axle offset (a controller that never reads it)."""
    st = exp.settings
    plant, track = exp.plant, exp.track
    period = st.simulation.control_period
    nstep = st.simulation.steps_per_tick
    planner = exp.planner
    geometry = plant.car.geometry
    speed_ctrl = exp.speed_controller
    projector = exp.projector
    length, closed = track.length, track.closed
    total_distance = length * exp.laps if closed else length
    limit = st.simulation.time_limit or (2.0 * exp.profile.duration * exp.laps + 30.0)
    ticks = int(math.ceil(limit / period)) + 1
    if max_ticks is not None:
        ticks = min(ticks, max_ticks)
    # Each tick's rows are packed as float64 bytes (0.15 µs; a numpy row assignment costs
    # 0.6): keeping per-tick tuples of float objects instead cost about 3 µs a tick in
    # allocation and cache misses.
    scalar_rows, ctrl_rows, tyre_rows = bytearray(), bytearray(), bytearray()
    tyre_view = plant.tyres.recorded_view()
    pack_scalars = struct.Struct(f"{len(SCALARS)}d").pack
    shapes = record.record_shapes() if record is not None else {}
    pack_ctrl = struct.Struct(f"{record_width(shapes)}d").pack if shapes else None

    # Fast scalar lookups on the uniform grids.
    desired_speed = track.sampler(exp.profile.speed)
    desired_curvature = track.sampler(track.curvature)
    wl, wr = track.width_left.tolist(), track.width_right.tolist()
    verge = track.verge
    n_samples = track.size
    ds = track.spacing
    preview = speed_ctrl.gains.preview

    stall_speed, stall_time = st.simulation.stall_speed, st.simulation.stall_time
    spin_slip = math.tan(SPIN_SIDESLIP)
    uniform_mu = (exp.friction.mu,) * 4 if not exp.friction.patches else None
    half_track, lf, lr = 0.5 * geometry.track_width, geometry.lf, geometry.lr
    # On a road with heights the lateral offset is measured across its surface: the CG's
    # offset from the path point along the banked road's lateral direction.
    raised = track.has_heights
    if raised:
        road_z = track.sampler(track.elevation)
        bank_cos, bank_sin = track.sampler(np.cos(track.bank)), track.sampler(np.sin(track.bank))
        secant = (1.0 / np.cos(track.bank)).tolist()  # planar → across the surface, by chord

    x0, y0, heading0 = exp.place_at_start()
    speed_ctrl.reset()

    warnings: list[str] = []
    mujoco.set_mju_user_warning(warnings.append)
    status = "finished"
    hint = projector.nearest_index(x0, y0, heading0)
    hint_la = hint
    laps_done, s_prev = 0, 0.0
    slow_since = None
    t_proj = t_plan = t_phys = 0.0
    clock = time.perf_counter
    prog = Progress(total_distance, progress)
    k = 0
    distance = 0.0
    # Bound methods and locals: the loop runs 100 times a simulated second, and attribute
    # lookups are a measurable share of its own cost.
    # The compiled walks from the hint, each falling back (on None: nothing near the
    # hint) to the projector's search from further away.
    read_state = plant.read_state
    project_near, project_far = projector.project_near, projector.project_far
    offset_near, offset_far = projector.offset_near, projector.offset_far
    lookahead, reference_curvature = planner.distance_ahead_of_cg, planner.curvature
    speed_step, advance = speed_ctrl.step, plant.advance
    isfinite, cos, sin = math.isfinite, math.cos, math.sin
    friction_at = exp.friction.at
    show_progress = prog.enabled
    try:
        while k < ticks:
            (px, py, pz, yaw, roll, pitch, vx, vy, yaw_rate, steering, lateral_accel,
             _) = read_state()
            if not isfinite(px + py + vx + yaw_rate):  # any inf or nan makes the sum one
                status = "non_finite"
                break
            if timing:
                t0 = clock()
            s, offset, dpsi, hint = project_near(px, py, yaw, hint) or \
                project_far(px, py, yaw)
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
                cross_track, _ = offset_near(px, py, yaw, hint) or \
                    offset_far(px, py, yaw, hint)
            xi = lookahead(vx)
            ax, ay = px + xi * cos_yaw, py + xi * sin_yaw
            eta_la, hint_la = offset_near(ax, ay, yaw, hint_la) or \
                offset_far(ax, ay, yaw, hint_la)
            if raised:  # the look-ahead offset across the banked surface there too
                eta_la *= secant[hint_la]
            if needs_front:
                fx, fy = px + lf * cos_yaw, py + lf * sin_yaw
                meas.front_axle_offset, _ = offset_near(fx, fy, yaw, hint) or \
                    offset_far(fx, fy, yaw, hint)
            if timing:
                t1 = clock()
                t_proj += t1 - t0
            kappa_ref = reference_curvature(eta_la, vx, xi)
            if timing:
                t_plan += clock() - t1
            kappa_des = desired_curvature(s)
            meas.vx, meas.vy, meas.yaw_rate, meas.steering = vx, vy, yaw_rate, steering
            meas.reference_curvature, meas.lookahead_offset = kappa_ref, eta_la
            meas.lookahead_distance, meas.heading_error = lr + xi, dpsi
            meas.path_curvature, meas.cross_track_error = kappa_des, cross_track
            # End conditions, judged on this tick's state: said now (a Gymnasium step
            # returns them with the observation), applied once the tick is recorded.
            i = int(s / ds)
            if i > n_samples - 1:
                i = n_samples - 1
            ending = None
            if offset > wl[i] + verge or -offset > wr[i] + verge:
                ending = "left_road"
            elif dpsi > SPIN_HEADING or dpsi < -SPIN_HEADING or \
                    abs(vy) > spin_slip * (vx if vx > 1.0 else 1.0):
                ending = "spun"
            elif distance >= total_distance:
                ending = "finished"
            elif vx < stall_speed:
                slow_since = (k + 1) * period if slow_since is None else slow_since
                if (k + 1) * period - slow_since >= stall_time:
                    ending = "stalled"
            else:
                slow_since = None
            steer_cmd = yield ending or ("time_limit" if k + 1 >= ticks and max_ticks is None
                                         else None)
            if steer_cmd is None:
                status = "controller_error"
                break
            v_des = desired_speed(s)
            v_ahead = desired_speed(s + (vx if vx > 1.0 else 1.0) * preview)
            torque = speed_step(vx, v_des, v_ahead, period)
            if uniform_mu:
                mu = uniform_mu
            else:
                mu = (friction_at(s + lf, offset + half_track),
                      friction_at(s + lf, offset - half_track),
                      friction_at(s - lr, offset + half_track),
                      friction_at(s - lr, offset - half_track))
            scalar_rows += pack_scalars(
                k * period, distance, px, py, pz, yaw, roll, pitch, vx, vy, yaw_rate,
                kappa_des, kappa_ref, yaw_rate / vx if vx > 0.5 else 0.0, steer_cmd,
                steering, cross_track, offset, dpsi, eta_la, v_des, lateral_accel, torque,
                mu[0], mu[1], mu[2], mu[3])
            if pack_ctrl is not None:
                ctrl_rows += pack_ctrl(*record.record_row)
            if tyre_view is not None:
                tyre_rows += tyre_view.tobytes()
            k += 1
            if ending is not None:
                status = ending
                break
            if interrupt is not None and interrupt.hit:
                status = "interrupted"
                break
            if timing:
                t4 = clock()
                advance(steer_cmd, torque, mu, nstep)
                t_phys += clock() - t4
            else:
                advance(steer_cmd, torque, mu, nstep)
            if warnings:
                status = "mujoco_warning"
                break
            if show_progress:
                prog.update(distance)
        else:
            if max_ticks is None:
                status = "time_limit"  # simulation.time_limit passed before the finish
    finally:
        mujoco.set_mju_user_warning(None)
        prog.close()
    return LoopEnd(status, k, max(distance, 0.0), scalar_rows, ctrl_rows,
                   tyre_rows if tyre_view is not None else None, warnings,
                   {"projection": t_proj, "planner": t_plan, "physics": t_phys})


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
    trace = Trace.from_buffers(end.scalar_rows, end.ctrl_rows, shapes, end.tyre_rows)
    trace.meta = {"scenario": exp.scenario.name, "track": exp.track.name,
                  "controller": exp.controller_name, "control_period": period}
    if timers is not None:
        timers.update(end.timers, controller=t_ctrl, wall=wall, ticks=end.ticks)
    within = True
    if hasattr(controller, "within_bounds_along") and end.ticks:
        within = controller.within_bounds_along(trace["vx"], trace["ctrl_delta_K"],
                                                trace["ctrl_delta_KR"], trace["ctrl_KN"])
    error = None
    if end.status == "controller_error":
        error = f"controller {exp.controller_name!r} {failure} at tick {k} " \
            f"(t = {k * period:.2f} s)"
    return RunResult(trace, end.status, wall, end.ticks * period, end.distance, exp, within,
                     end.warnings[:5], error, started)


def _describe_error(exc: Exception) -> str:
    text = " ".join(str(exc).split())[:200]
    return f"raised {type(exc).__name__}" + (f": {text}" if text else "")
