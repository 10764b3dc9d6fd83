"""The plant: the compiled scene, the car, its tyres and aerodynamic drag, stepped in C."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco

import tracks

from .car import Car, VehicleState
from .scene import SceneSettings, build_scene
from .speed_control import AIR_DENSITY, SpeedController
from .tyres import TyreModel, TyreSettings

DRAG_AREA = 0.7  # Cd·A (m²) of a mid-size saloon
ROLLING_TORQUE = 16.0  # per wheel, the spin joints' frictionloss (N·m)


@dataclass(frozen=True)
class PlantSettings:
    scene: SceneSettings = SceneSettings()
    tyres: TyreSettings = TyreSettings()
    drag_area: float = DRAG_AREA


class Plant:
    """One simulated car. ``advance`` holds the commands over a control period."""

    def __init__(self, track: tracks.Centreline | None, settings: PlantSettings):
        self.settings = settings
        self.model, self.data = build_scene(track, settings.scene)
        self.car = Car(self.model, self.data)
        # The car's state reader itself, not a method wrapping it: one call less a tick.
        self.state: Callable[[], VehicleState] = self.car.state
        self.tyres = TyreModel(self.model, self.data, settings.tyres)
        self._chassis = self.model.body("chassis").id
        self._drag_force = self.data.xfrc_applied[self._chassis]  # views into MjData
        self._qvel = self.data.qvel
        self._drag_factor = 0.5 * AIR_DENSITY * settings.drag_area  # ½ρ·CdA
        self.timestep = settings.scene.timestep
        if settings.tyres.mode == "scheduled":
            from .identify import calibrate_tyres  # needs the plant: import here

            calibrate_tyres(self)

    @property
    def rolling_torque(self) -> float:
        return 4 * ROLLING_TORQUE

    def speed_controller(self) -> SpeedController:
        """A speed controller for this car: its mass, wheel radius and resistances."""
        g = self.car.geometry
        return SpeedController(g.mass, g.wheel_radius, self.rolling_torque,
                               self.settings.drag_area)

    def place(self, x: float, y: float, yaw: float, speed: float) -> None:
        self.car.place(x, y, yaw, speed)

    def advance(self, steering: float, torque: float, mu: tuple[float, float, float, float],
                nstep: int, vx: float | None = None) -> None:
        """Apply commands and tyre settings, then run ``nstep`` physics steps. ``vx`` (the
        forward speed that schedules the tyres) is measured here unless given."""
        self.tyres.update(self._forward_speed() if vx is None else vx, mu)
        self.car.set_steering(steering)
        self.car.set_torque(torque)
        self._apply_drag()
        mujoco.mj_step(self.model, self.data, nstep=nstep)

    def _forward_speed(self) -> float:
        q, v = self.data.qpos, self._qvel
        qw, qz = q[3], q[6]
        yaw = math.atan2(2 * qw * qz, 1 - 2 * qz * qz)
        return v[0] * math.cos(yaw) + v[1] * math.sin(yaw)

    def _apply_drag(self) -> None:
        vx, vy = self._qvel[:2].tolist()  # plain floats: numpy scalar maths is slower
        speed = math.hypot(vx, vy)
        k = self._drag_factor * speed
        force = self._drag_force
        force[0], force[1] = -k * vx, -k * vy
