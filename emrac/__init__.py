"""The EMRAC lateral controller, its nominal model and reference-model design, the
look-ahead planner and the baseline controllers. numpy and scipy only: no MuJoCo, no
Rerun, no files."""

from .adaptive import AdaptationGains, Emrac
from .design import DesignSchedule, DesignWeights, ReferenceDesign, design
from .interface import Controller, Measurement
from .model import ACTUATOR_MODELS, VehicleParams, lateral_model
from .planner import LookAhead, LookAheadPlanner

__all__ = [
    "ACTUATOR_MODELS", "AdaptationGains", "Controller", "DesignSchedule", "DesignWeights",
    "Emrac", "LookAhead", "LookAheadPlanner", "Measurement", "ReferenceDesign",
    "VehicleParams", "design", "lateral_model",
]
