"""Typed settings: a validated scenario turned, once, into the objects a run is built from.

``Scenario.values`` (the checked nested dict) stays the form that overrides, hashes and
sweeps work on; everything that builds or drives a run reads ``Scenario.settings``
instead, so a key is spelled in one place (here) and its type is known downstream.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tracks
from emrac import AdaptationGains, DesignWeights, LookAhead, VehicleParams
from sim.physics.scene import SceneSettings, SteeringSettings
from sim.physics.tyres import FrictionMap, FrictionPatch, TyreSettings
from tracks import InputError


@dataclass(frozen=True)
class TrackChoice:
    """``spec`` a shipped track's name or a centreline CSV's path; ``smoothing`` and
    ``verge`` (m) as ``tracks.load_track`` takes them."""

    spec: str
    smoothing: float
    verge: float
    hills: float = 0.0  # m: crests added along the track (tracks.with_heights)
    banking: float = 0.0  # rad: the tightest corner's bank, the others in proportion


@dataclass(frozen=True)
class SimulationSettings:
    """Physics ``timestep`` and ``control_period`` (s); ``time_limit`` (s, 0: twice the
    profile's duration plus 30 s); a car slower than ``stall_speed`` (m/s) for
    ``stall_time`` (s) has stalled."""

    timestep: float
    control_period: float
    time_limit: float
    stall_speed: float
    stall_time: float

    @property
    def steps_per_tick(self) -> int:
        """Physics steps per control period (the scenario check makes it whole)."""
        return int(round(self.control_period / self.timestep))


@dataclass(frozen=True)
class BaselineSettings:
    """Stanley's gain k and softening speed (m/s)."""

    stanley_gain: float
    stanley_softening: float


@dataclass(frozen=True)
class Settings:
    """Everything a scenario says, typed. ``vehicle`` is the controller's nominal model,
    deliberately not the plant's identified one; ``scene`` is the plant's."""

    name: str
    description: str
    laps: int
    controller: str  # a registered name or module:Class / file.py:Class (path resolved)
    controller_options: dict[str, Any]  # keyword arguments for the controller's class
    track: TrackChoice
    speed: tracks.SpeedLimits
    simulation: SimulationSettings
    friction: FrictionMap
    scene: SceneSettings
    nominal_model: VehicleParams
    design: DesignWeights
    adaptation: AdaptationGains
    lookahead: LookAhead
    baselines: BaselineSettings


def build_settings(v: dict, source: str, resolve: Callable[[str], Path],
                   controller: str) -> Settings:
    """The typed settings of a checked scenario dict ``v``; ``resolve`` turns a path
    written in the scenario into one to open, ``controller`` is the checked spec. A value
    the dataclasses refuse is an ``InputError`` naming the scenario (the schema's ranges
    catch nearly all first)."""
    try:
        return _build(v, resolve, controller)
    except ValueError as exc:
        raise InputError(source, str(exc)) from None


def _build(v: dict, resolve: Callable[[str], Path], controller: str) -> Settings:
    def path_or_none(text: str) -> Path | None:
        return resolve(text) if text else None

    tr, sp, sim, st = v["track"], v["speed"], v["simulation"], v["steering"]
    cm = v["controller_model"]
    name = tr["name"]
    file, hash_, chain = name.partition("#")  # FILE.xodr#ID,ID: the roads of a file
    track_spec = str(resolve(file)) + hash_ + chain \
        if file.endswith((".csv", ".xodr")) else name
    friction = FrictionMap(v["friction"]["mu"], tuple(
        FrictionPatch(p["s_start"], p["s_end"], p["mu"], p["lateral_min"], p["lateral_max"])
        for p in v["friction"]["patches"]))
    scene = SceneSettings(
        timestep=sim["timestep"], steering=SteeringSettings(st["mode"], st["delay"], st["lag"]),
        model_path=path_or_none(v["vehicle"]["model"]),
        tyres=TyreSettings(v["tyres"]["mode"], path_or_none(v["tyres"]["params_file"])))
    vehicle = VehicleParams(
        mass=cm["mass"], yaw_inertia=cm["yaw_inertia"], lf=cm["lf"], lr=cm["lr"],
        # the scale is a mismatch knob: both stiffnesses move together
        cornering_stiffness_front=cm["cornering_stiffness_front"]
        * cm["cornering_stiffness_scale"],
        cornering_stiffness_rear=cm["cornering_stiffness_rear"] * cm["cornering_stiffness_scale"],
        # the ideal actuator drops the state, so its time constant means nothing
        actuator_time_constant=cm["actuator_time_constant"]
        if cm["actuator_model"] != "none" else 0.0,
        actuator_model=cm["actuator_model"], steer_limit=cm["steer_limit"],
        steer_rate_limit=cm["steer_rate_limit"])
    d, la = v["design"], v["lookahead"]
    return Settings(
        name=v["name"], description=v["description"], laps=v["laps"],
        controller=controller,
        controller_options=copy.deepcopy(v["controller_options"]),
        track=TrackChoice(track_spec, tr["smoothing"], tr["verge"], tr["hills"],
                          tr["banking"]),
        speed=tracks.SpeedLimits(v_max=sp["v_max"], lateral_accel=sp["lateral_accel"],
                                 accel=sp["accel"], brake=sp["brake"], v_start=sp["v_start"],
                                 friction_fraction=sp["friction_fraction"]),
        simulation=SimulationSettings(sim["timestep"], sim["control_period"],
                                      sim["time_limit"], sim["stall_speed"],
                                      sim["stall_time"]),
        friction=friction, scene=scene, nominal_model=vehicle,
        design=DesignWeights(tuple(d["state_weights"]), d["input_weight"],
                             d["lyapunov_weight"]),
        adaptation=AdaptationGains(**v["adaptation"]),
        lookahead=LookAhead(la["time"], la["minimum"], la["maximum"], la["exact"]),
        baselines=BaselineSettings(v["baselines"]["stanley_gain"],
                                   v["baselines"]["stanley_softening"]))

