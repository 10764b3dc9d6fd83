"""The plant: the compiled scene, the car, its tyres and aerodynamic drag, stepped in C."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco

import tracks

from .car import Car, VehicleState
from .scene import ROLLING_TORQUE, SceneSettings, build_scene, static_wheel_loads
from .speed_control import AIR_DENSITY, SpeedController
from .tyres import TyreModel, TyreParameters

DRAG_AREA = 0.7  # Cd·A (m²) of a mid-size saloon


@dataclass(frozen=True)
class PlantSettings:
    scene: SceneSettings = SceneSettings()
    drag_area: float = DRAG_AREA


class Plant:
    """One simulated car. ``advance`` holds the commands over a control period."""

    def __init__(self, track: tracks.Centreline | None, settings: PlantSettings):
        self.settings = settings
        tyres = settings.scene.tyres
        params = TyreParameters.load(tyres.params_file) if tyres.uses_plugin else None
        self.model, self.data = build_scene(track, settings.scene, params)
        self.car = Car(self.model, self.data)
        # The car's state reader itself, not a method wrapping it: one call less a tick.
        self.state: Callable[[], VehicleState] = self.car.state
        self.read_state: Callable[[], tuple] = self.car.read_state  # the same, a plain tuple
        self.static_loads = static_wheel_loads(self.model)
        self.tyres = TyreModel(self.model, self.data, tyres, params, self.static_loads)
        self._chassis = self.model.body("chassis").id
        # Views into MjData (memoryviews: their items cost less than an array's to access)
        self._drag_force = memoryview(self.data.xfrc_applied[self._chassis])
        self._qvel = memoryview(self.data.qvel)
        self._drag_factor = 0.5 * AIR_DENSITY * settings.drag_area  # ½ρ·CdA
        self.timestep = settings.scene.timestep
        # Bound once: advance runs 100 times a simulated second.
        self._set_mu, self._set_steering = self.tyres.update, self.car.set_steering
        self._set_torque, self._step = self.car.set_torque, mujoco.mj_step

    @property
    def rolling_torque(self) -> float:
        """Total rolling-resistance torque of the four wheels at rest load (N·m)."""
        params = self.tyres.params
        if params is None:
            return 4 * ROLLING_TORQUE
        return float(sum(params.rolling_torque(f) for f in self.static_loads))

    def speed_controller(self) -> SpeedController:
        """A speed controller for this car: its mass, wheel radius and resistances."""
        g = self.car.geometry
        return SpeedController(g.mass, g.wheel_radius, self.rolling_torque,
                               self.settings.drag_area)

    def place(self, x: float, y: float, yaw: float, speed: float, height: float = 0.0
              ) -> None:
        self.car.place(x, y, yaw, speed, height)
        self.tyres.forget()

    def advance(self, steering: float, torque: float, mu: tuple[float, float, float, float],
                nstep: int) -> None:
        """Apply commands and each wheel's road friction, then run ``nstep`` physics
        steps."""
        self._set_mu(mu)
        self._set_steering(steering)
        self._set_torque(torque)
        # aerodynamic drag ½ρ·CdA·|v|·v at the CG, in plain floats (numpy scalars are slower)
        qvel = self._qvel
        vx, vy = qvel[0], qvel[1]
        k = self._drag_factor * math.hypot(vx, vy)
        force = self._drag_force
        force[0], force[1] = -k * vx, -k * vy
        self._step(self.model, self.data, nstep=nstep)
