"""Identification tests of the car: steady-state circles (axle cornering stiffness and
understeer gradient from a single-track fit), friction-limit ramps and a steering step.

These are the numbers that tell a user how the plant differs from the controller's
no-slip model. ``calibrate_tyres`` uses the same steady-state circle to tune the scheduled
tyre softness to its target cornering stiffness on the compiled car.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from tracks import GRAVITY

from .plant import Plant, PlantSettings
from .scene import SceneSettings, SteeringSettings
from .tyres import TyreSettings

CONTROL_PERIOD = 0.01


@dataclass(frozen=True)
class SteadyState:
    speed: float
    steering: float
    vy: float
    yaw_rate: float
    lateral_accel: float


def drive(plant: Plant, speed: float, steering, duration: float, mu: float = 1.0,
          period: float = CONTROL_PERIOD, until=None) -> list:
    """Drive at ``speed`` with ``steering(t)`` (a float or a function of time) for
    ``duration`` s, holding commands over ``period``; returns the state after each period.
    ``until(state)`` ends the drive early when it turns true (checked before each step)."""
    nstep = int(round(period / plant.timestep))
    ctrl = plant.speed_controller()
    plant.place(0.0, 0.0, 0.0, speed)
    states = []
    wheel_mu = (mu, mu, mu, mu)
    steer_fn = steering if callable(steering) else (lambda _t: steering)
    for k in range(int(round(duration / period))):
        st = plant.state()
        if until is not None and until(st):
            break
        torque = ctrl.step(st.vx, speed, speed, period)
        plant.advance(steer_fn(k * period), torque, wheel_mu, nstep)
        states.append(plant.state())
    return states


def steady_circle(plant: Plant, speed: float, steering: float, duration: float = 5.0
                  ) -> SteadyState:
    states = drive(plant, speed, steering, duration)
    tail = states[-int(1.0 / CONTROL_PERIOD):]
    mean = {k: float(np.mean([getattr(s, k) for s in tail]))
            for k in ("vx", "vy", "yaw_rate", "steering")}
    return SteadyState(mean["vx"], mean["steering"], mean["vy"], mean["yaw_rate"],
                       mean["vx"] * mean["yaw_rate"])


def single_track_fit(plant: Plant, points: list[SteadyState]) -> tuple[float, float, float]:
    """Axle cornering stiffnesses (N/rad) and understeer gradient (deg/g), least squares
    through the origin over steady states at one speed.

    Steady state: Fyf = m ay lr/L, Fyr = m ay lf/L; slip angles αf = δ − (vy + lf r)/vx,
    αr = −(vy − lr r)/vx; δ = L r/vx + K ay.
    """
    g = plant.car.geometry
    ay = np.array([p.lateral_accel for p in points])
    af = np.array([p.steering - (p.vy + g.lf * p.yaw_rate) / p.speed for p in points])
    ar = np.array([-(p.vy - g.lr * p.yaw_rate) / p.speed for p in points])
    fyf, fyr = g.mass * ay * g.lr / g.wheelbase, g.mass * ay * g.lf / g.wheelbase
    cf = float(fyf @ af / (af @ af))
    cr = float(fyr @ ar / (ar @ ar))
    excess = np.array([p.steering - g.wheelbase * p.yaw_rate / p.speed for p in points])
    gradient = float(excess @ ay / (ay @ ay))
    return cf, cr, math.degrees(gradient) * GRAVITY


def _circle_steering(plant: Plant, speed: float, lateral_accel: float) -> float:
    g = plant.car.geometry
    return g.wheelbase * lateral_accel / speed**2


def calibrate_tyres(plant: Plant, speed: float = 15.0, iterations: int = 2) -> None:
    """Refine the scheduled softness gains so the car's measured axle cornering stiffness
    meets the targets: Cα ∝ 1/k, so k ← k · Cα,measured / Cα,target (two passes from the
    regulariser-based first guess land within about 1 %)."""
    tyres = plant.tyres
    targets = np.array([tyres.settings.cornering_stiffness_front,
                        tyres.settings.cornering_stiffness_rear])
    steer = _circle_steering(plant, speed, 1.5)
    for _ in range(iterations):
        point = steady_circle(plant, speed, steer, duration=4.0)
        cf, cr, _ = single_track_fit(plant, [point])
        tyres.scale_gains(cf / targets[0], cr / targets[1])
    mujoco.mj_resetData(plant.model, plant.data)


def friction_limit(plant: Plant, mu: float, speed: float = 15.0, ramp: float = 0.02
                   ) -> float:
    """Peak lateral acceleration (m/s², body frame, 0.5 s moving average) while the
    steering ramps up slowly (``ramp`` rad/s) at constant speed on a road of friction
    ``mu``. The ramp ends once the car lets go (side-slip beyond 10° or roll beyond 8°)."""
    slip, roll = math.tan(math.radians(10)), math.radians(8)

    def let_go(st) -> bool:
        return abs(st.vy) > slip * max(st.vx, 1.0) or abs(st.roll) > roll

    states = drive(plant, speed, lambda t: ramp * t, 12.0 * mu / 0.6 + 4.0, mu=mu,
                   until=let_go)
    ay = [abs(s.lateral_accel) for s in states]
    window = int(0.5 / CONTROL_PERIOD)
    return float(np.convolve(ay, np.ones(window) / window, mode="valid").max())


def steering_step(plant: Plant, step: float = 0.02, speed: float = 15.0
                  ) -> tuple[float, float]:
    """Dead time (first 1 % of the step) and 63 % time (s) of the applied front steering
    angle after a step in the command, sampled at every physics step."""
    dt, t_step = plant.timestep, 0.2
    states = drive(plant, speed, lambda t: step if t >= t_step - 1e-12 else 0.0,
                   t_step + 1.0, period=dt)
    times = np.arange(1, len(states) + 1) * dt - t_step  # each state is a step's end
    angles = np.array([s.steering for s in states])
    final = np.mean(angles[-50:])
    dead = times[np.argmax(angles > 0.01 * final)] - dt  # sample when it left
    t63 = times[np.argmax(angles > 0.63 * final)]
    return float(dead), float(t63)


def identify(tyre_mode: str = "scheduled", speeds=(10.0, 15.0, 20.0),
             mus=(0.3, 0.6, 1.0), steering: SteeringSettings | None = None,
             timestep: float = 0.002) -> dict:
    """All identification figures, as the ``identify --json`` object."""
    steering = steering or SteeringSettings()
    settings = PlantSettings(scene=SceneSettings(timestep=timestep, steering=steering),
                             tyres=TyreSettings(mode=tyre_mode))
    plant = Plant(None, replace(settings, scene=replace(settings.scene,
                                                        steering=SteeringSettings("none"))))
    cfs, crs, grads = [], [], []
    penetration = 0.0
    for v in speeds:
        points = [steady_circle(plant, v, _circle_steering(plant, v, a)) for a in (1.0, 2.0)]
        penetration = max(penetration, _max_penetration(plant))
        cf, cr, k = single_track_fit(plant, points)
        cfs.append(cf)
        crs.append(cr)
        grads.append(k)
    limits = [{"mu": mu, "lateral_accel_max_mps2": friction_limit(plant, mu)} for mu in mus]
    warnings_count = _warnings(plant)
    step_plant = Plant(None, settings)
    dead, t63 = steering_step(step_plant)
    warnings_count += _warnings(step_plant)
    return {
        "tyre": tyre_mode,
        "speeds_mps": list(speeds),
        "cornering_stiffness_front_n_per_rad": cfs,
        "cornering_stiffness_rear_n_per_rad": crs,
        "target_cornering_stiffness_front_n_per_rad": settings.tyres.cornering_stiffness_front,
        "target_cornering_stiffness_rear_n_per_rad": settings.tyres.cornering_stiffness_rear,
        "understeer_gradient_deg_per_g": grads,
        "friction_limit": limits,
        "steering_delay_configured_s": steering.effective_delay,
        "steering_dead_time_s": dead,
        "steering_t63_s": t63,
        "mujoco_warnings": warnings_count,
        "max_penetration_m": penetration,
    }


def _warnings(plant: Plant) -> int:
    return int(sum(plant.data.warning[i].number for i in range(len(plant.data.warning))))


def _max_penetration(plant: Plant) -> float:
    d = plant.data
    return float(max([-d.contact.dist[i] for i in range(d.ncon)] + [0.0]))
