"""Controllers: kinematic backstepping, adaptive torque control, model-based (computed torque)."""
from mobman.control.base import ControlOutput as ControlOutput, Controller as Controller
from mobman.control.kinematic import BacksteppingKinematic as BacksteppingKinematic, TASK_ROWS as TASK_ROWS
from mobman.control.adaptive import AdaptiveController as AdaptiveController, KnownParameterController as KnownParameterController
from mobman.control.computed_torque import ComputedTorqueController as ComputedTorqueController
from mobman.control.user import LawController as LawController

__all__ = ["ControlOutput", "Controller", "BacksteppingKinematic", "TASK_ROWS", "AdaptiveController",
           "KnownParameterController", "ComputedTorqueController", "LawController"]
