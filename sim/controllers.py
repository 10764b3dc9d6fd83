"""Building a scenario's lateral controller behind the shared interface."""

from __future__ import annotations

import emrac
from emrac import AdaptationGains, DesignWeights, Emrac, VehicleParams

from .scenario import Scenario


def vehicle_params(sc: Scenario) -> VehicleParams:
    """The controller's nominal vehicle: the scenario's, deliberately not the plant's
    identified one."""
    cm = sc["controller_model"]
    tau = cm["actuator_time_constant"] if cm["actuator_model"] != "none" else 0.0
    return VehicleParams(
        mass=cm["mass"], yaw_inertia=cm["yaw_inertia"], lf=cm["lf"], lr=cm["lr"],
        cornering_stiffness_front=cm["cornering_stiffness_front"],
        cornering_stiffness_rear=cm["cornering_stiffness_rear"],
        actuator_time_constant=tau, actuator_model=cm["actuator_model"],
        steer_limit=cm["steer_limit"], steer_rate_limit=cm["steer_rate_limit"],
    )


def design_weights(sc: Scenario) -> DesignWeights:
    d = sc["design"]
    return DesignWeights(tuple(d["state_weights"]), d["input_weight"], d["lyapunov_weight"])


def make_controller(sc: Scenario, name: str | None = None) -> emrac.Controller:
    name = name or sc["controller"]
    params = vehicle_params(sc)
    period = sc["simulation.control_period"]
    if name == "emrac":
        return Emrac(params, period, AdaptationGains(**sc["adaptation"]), design_weights(sc))
    from emrac import baselines  # the baseline controllers

    if name == "lqr":
        return baselines.Lqr(params, period, design_weights(sc))
    if name == "pure-pursuit":
        return baselines.PurePursuit(params, period)
    if name == "stanley":
        b = sc["baselines"]
        return baselines.Stanley(params, period, b["stanley_gain"], b["stanley_softening"])
    raise AssertionError(name)  # the scenario schema admits only the names above
