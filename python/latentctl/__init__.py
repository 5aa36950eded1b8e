"""latentctl: latent-space control with semantic constraints for quadruped locomotion.

The compiled core (``latentctl._core``) holds the robot model, kinematics and statics; this package
re-exports what users need. Everything is SI and in the base frame (docs/design.md#frames-and-state).
"""

from latentctl._core import (
    NetworkOracle,
    RobotModel,
    StabilityOracle,
    __version__,
    ground_frame,
    num_threads,
    set_num_threads,
    signed_distance,
    support_margin,
    support_polygon,
)
from latentctl.robots import (
    DEFAULT_FEET,
    LEG_NAMES,
    Robot,
    available_robots,
    joint_limit_profile,
    load_robot,
    robot_data_dir,
)

__all__ = [
    "DEFAULT_FEET",
    "LEG_NAMES",
    "NetworkOracle",
    "Robot",
    "RobotModel",
    "StabilityOracle",
    "__version__",
    "available_robots",
    "ground_frame",
    "joint_limit_profile",
    "load_robot",
    "num_threads",
    "robot_data_dir",
    "set_num_threads",
    "signed_distance",
    "support_margin",
    "support_polygon",
]
