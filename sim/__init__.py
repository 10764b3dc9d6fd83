"""The simulator: a MuJoCo car driven around a track by a lateral controller.

The Python API (``sim.frontends.api``) is here at the package root, imported on first use so that
``emrac-sim`` and ``python -m sim`` start quickly::

    import sim
    result = sim.run("gaydon", overrides={"speed.v_max": 18.0}, controller="lqr")
    result.status, result.metrics["cross_track_rms_m"], result.trace.num_rows
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "run": "sim.frontends.api", "Result": "sim.frontends.api", "scenarios": "sim.frontends.api",
    "load_scenario": "sim.experiment.scenario", "Scenario": "sim.experiment.scenario",
    "register_controller": "sim.experiment.controllers", "Measurement": "emrac.interface",
    "InputError": "tracks.errors",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'sim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
