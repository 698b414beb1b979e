"""ROS-free core: the model, its loader, motion laws, kinematics, inverse and
direct dynamics, actuator models, the simulated plant, URDF.

Never imports rclpy, so it runs anywhere numpy and numba do, and the nodes stay
thin. The model is constant (:mod:`.model`, built by :mod:`.loader`); the
algorithms are functions over it returning per-evaluation data (:mod:`.data`);
kinematics and inverse dynamics have one implementation, the compiled kernels
of :mod:`.fast`, checked by independent numpy methods (dense solve, virtual
powers, finite differences).
"""
from .data import InverseDynamics, Kinematics, Loads
from .errors import AssemblyError, ConfigError, HandarmError, MotionError
from .kinematics import kinematics, loop_residuals
from .loader import build_model, load_model
from .model import CONTROL_NAMES, Model
from .motion import Motion, ParameterLaw, build_motion, load_motion

__all__ = [
    "AssemblyError", "ConfigError", "HandarmError", "MotionError", "Kinematics", "InverseDynamics", "Loads",
    "kinematics", "loop_residuals", "CONTROL_NAMES", "Model", "build_model", "load_model", "Motion",
    "ParameterLaw", "build_motion", "load_motion",
]
