"""The controllers' default options, each written once.

The constructors in :mod:`mobman.control` and the typed scenario configuration
(:mod:`mobman.scenarios.config`) both take their defaults from here, so a scenario that
leaves an option out runs exactly what the constructor would run without it.
"""

from __future__ import annotations

__all__ = ["ROWS", "INVERSE", "DAMPING", "K", "K1", "GAMMA", "PARAMETER_SET", "SIGMA", "E_MODIFICATION",
           "DEAD_ZONE", "KP", "KZETA", "KI", "PRIORITY_K", "K_THETA", "W_SPEED", "W_HEADING", "W_YAW", "EPSILON",
           "ADAPTATION", "COMPOSITE_GAIN", "FILTER_BANDWIDTH", "LAMBDA_MAX", "OBJECTIVE", "K_OBJECTIVE", "FD_ORDER", "RAMP"]

# -- kinematic backstepping (BacksteppingKinematic, controller.rows/inverse/damping/K)
ROWS: tuple[str, ...] = ("x_dot", "y_dot", "x", "y", "z")
"""Task rows: base velocity (x_dot, y_dot) and end-effector position (x, y, z), all of them."""
INVERSE = "dls"
"""Inverse of the task Jacobian: damped least squares."""
DAMPING = 0.0
"""Damping of the DLS inverse (k)."""
K = 1.0
"""Gain of the end-effector rows."""

# -- torque levels (AdaptiveController, KnownParameterController; controller.K1, Gamma, ...)
K1 = 80.0
"""Velocity-error gain of the torque level (thesis Table 5.4)."""
GAMMA = 10.0
"""Adaptation gain (the SPD Gamma of p_hat_dot = -Gamma^-1 Y^T eta_e)."""
PARAMETER_SET = "minimal"
"""The parameters the adaptive law estimates."""
SIGMA = 0.0
"""sigma-modification (0: off)."""
E_MODIFICATION = False
"""e-modification: sigma scaled by |eta_e|."""
DEAD_ZONE = 0.0
"""No adaptation while |eta_e| <= dead_zone (0: off)."""
ADAPTATION = "gradient"
"""Update law: "gradient" (the tracking error only, Eq. 3.34) or "composite" (with the prediction error)."""
COMPOSITE_GAIN = 1.0
"""Weight kappa of the prediction error of the filtered torque (composite adaptation)."""
FILTER_BANDWIDTH = 5.0
"""Bandwidth lam (1/s) of the first-order filter lam / (s + lam) of composite adaptation."""

# -- computed torque (ComputedTorqueController; controller.Kp, Kzeta, Ki)
KP = 1.0
"""Gain on the composite error r."""
KZETA = 1.0
"""Gain on the zeta error."""
KI = 0.0
"""Integral gain (0: no integral state)."""

# -- task priority (TaskPriorityKinematic; the [improved] table)
PRIORITY_K = 2.0
"""End-effector gain K of the primary task."""
K_THETA = 2.0
"""Heading gain of the secondary task."""
W_SPEED = 0.0
"""Weight of the base-speed row of the secondary task."""
W_HEADING = 1.0
"""Weight of the heading row of the secondary task."""
W_YAW = 1.0
"""Weight of the arm's world-yaw row of the secondary task."""
EPSILON = 0.05
"""Singular value below which the variable damping starts."""
LAMBDA_MAX = 0.05
"""Damping at a zero singular value."""
OBJECTIVE = "none"
"""Null-space objective."""
K_OBJECTIVE = 0.0
"""Gain of the null-space objective."""
FD_ORDER = 2
"""Order of the central difference for eta_c_dot (its step follows from the order)."""
RAMP = 0.0
"""Soft-start time in s (0: none)."""
