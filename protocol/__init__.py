"""Sans-I/O implementation of the Pioneer / ARIA robot serial protocol (see the fact sheet)."""

from .errors import ProtocolError
from .geometry import ROBOT_PARAMS, RobotParams, SonarPose, params_for

__all__ = [
    "ROBOT_PARAMS",
    "ProtocolError",
    "RobotParams",
    "SonarPose",
    "params_for",
]
