"""Identification of the minimal inertial parameters from measured motion and torques.

See :func:`identify` and docs/theory.md, section 10, "Identification".
"""

from mobman.identify.core import (
    IdentificationData,
    IdentificationResult,
    identify,
    load_data,
    true_minimal,
    validate,
)
from mobman.identify.physical import physical_parameters

__all__ = ["IdentificationData", "IdentificationResult", "identify", "load_data", "physical_parameters",
           "true_minimal", "validate"]
