"""UR5/UR5e kinematics: DH forward kinematics, Jacobian, closed-form and damped-least-squares IK, Fourier-series FK.

Frames: `base` is the UR controller's Base frame (DH frame 0; the URDF `base_link` is it turned by pi about z),
`flange` is the URDF `tool0`. See `grasp.kinematics.dh`.
"""

from grasp.kinematics.dh import NOMINAL_MODELS, T_BASELINK_BASE, UR5, UR5E, DHParameters
from grasp.kinematics.dls_ik import DLSResult, pose_error, solve_dls
from grasp.kinematics.fourier import FourierKinematics
from grasp.kinematics.limits import UR_JOINT_LIMITS, JointLimits
from grasp.kinematics.ur_kinematics import URKinematics

__all__ = ["NOMINAL_MODELS", "T_BASELINK_BASE", "UR5", "UR5E", "DHParameters", "DLSResult", "pose_error",
           "solve_dls", "FourierKinematics", "UR_JOINT_LIMITS", "JointLimits", "URKinematics"]
