"""Building the physics scene with MjSpec: the car, the ground, the road mesh, tyre contact
pairs and the steering actuator's delay and lag, all set before compiling."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco

import models
import tracks
from tracks import InputError

WHEELS = ("fl", "fr", "rl", "rr")
FRONT = ("fl", "fr")


@dataclass(frozen=True)
class SteeringSettings:
    """The steering actuator: ``mode`` "lag" (transport delay then first-order lag) or
    "none" (the command goes straight to the steer servos); ``delay`` and ``lag`` in s."""

    mode: str = "lag"
    delay: float = 0.06
    lag: float = 0.04

    @property
    def effective_delay(self) -> float:
        return 0.0 if self.mode == "none" else self.delay

    @property
    def effective_lag(self) -> float:
        return 0.0 if self.mode == "none" else self.lag


@dataclass(frozen=True)
class SceneSettings:
    timestep: float = 0.002
    steering: SteeringSettings = SteeringSettings()
    model_path: Path | None = None


def load_car_spec(path: Path | None = None) -> mujoco.MjSpec:
    """The car's MjSpec; a malformed or missing file is an InputError naming it."""
    path = Path(path) if path is not None else models.CAR_XML
    if not path.is_file():
        raise InputError(path, "no such model file (expected MJCF XML)")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # MuJoCo raises ValueError with the parser's message
        message = " ".join(str(exc).split())
        raise InputError(path, f"invalid MJCF: {message[:200]}") from None
    required = ["chassis"] + [f"hub_{w}" for w in WHEELS] + [f"wheel_{w}" for w in WHEELS]
    names = {b.name for b in spec.bodies}
    missing = [n for n in required if n not in names]
    acts = {a.name for a in spec.actuators}
    missing += [a for a in ["steer_fl", "steer_fr"] + [f"wheel_{w}" for w in WHEELS]
                if a not in acts]
    geoms = {g.name for g in spec.geoms}
    missing += [f"tyre_{w}" for w in WHEELS if f"tyre_{w}" not in geoms]
    if missing:
        raise InputError(path, f"the car model lacks {', '.join(missing)} (bodies, actuators "
                         "and tyre geoms are found by name)")
    return spec


def build_scene(track: tracks.Centreline | None, settings: SceneSettings
                ) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Compile the car on a ground plane; the track's road mesh goes in as visual geoms."""
    spec = load_car_spec(settings.model_path)
    spec.option.timestep = settings.timestep
    _add_ground(spec, track)
    _apply_steering(spec, settings.steering, settings.timestep)
    try:
        model = spec.compile()
    except Exception as exc:
        raise InputError(settings.model_path or models.CAR_XML,
                         f"cannot compile the scene: {' '.join(str(exc).split())[:200]}"
                         ) from None
    return model, mujoco.MjData(model)


def _add_ground(spec: mujoco.MjSpec, track: tracks.Centreline | None) -> None:
    # The plane collides only through explicit tyre pairs (contype 0), so each wheel's
    # friction and softness can be set per tick.
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1],
                            contype=0, conaffinity=0, rgba=[0.3, 0.42, 0.25, 1], group=2)
    for wheel in WHEELS:
        spec.add_pair(name=f"tyre_{wheel}_floor", geomname1="floor", geomname2=f"tyre_{wheel}",
                      condim=3, friction=[1.0, 1.0, 0.005, 0.0001, 0.0001])
    spec.worldbody.add_light(pos=[0, 0, 50], dir=[0, 0, -1])
    if track is None:
        return
    mesh = tracks.road_mesh(track, station_spacing=4.0)
    for part, rgba in zip(mesh.parts, ([0.25, 0.26, 0.27, 1], [0.28, 0.47, 0.23, 1],
                                       [0.92, 0.92, 0.9, 1]), strict=True):
        # Flat and visual only: shell inertia, since a ribbon has no volume.
        spec.add_mesh(name=f"track_{part.name}", uservert=part.vertices.ravel().tolist(),
                      userface=part.faces.ravel().tolist(),
                      inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
        spec.worldbody.add_geom(name=f"track_{part.name}", type=mujoco.mjtGeom.mjGEOM_MESH,
                                meshname=f"track_{part.name}", contype=0, conaffinity=0,
                                group=1, rgba=rgba, pos=[0, 0, 0.001])


def _apply_steering(spec: mujoco.MjSpec, steering: SteeringSettings, timestep: float) -> None:
    for wheel in FRONT:
        act = spec.actuator(f"steer_{wheel}")
        delay, lag = steering.effective_delay, steering.effective_lag
        if delay > 0:
            # MuJoCo's history delay lands one physics step late (measured: 60 ms gave
            # 62 ms), so ask for one step less to get the configured transport delay.
            act.delay = max(delay - timestep, 0.0)
            act.nsample = int(math.ceil(delay / timestep)) + 2
        if lag > 0:
            act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
            act.dynprm[0] = lag
        else:
            act.dyntype = mujoco.mjtDyn.mjDYN_NONE
