"""The robot: profile (Tables 2.1, 5.1, 5.2, section 6.2), leg FK / IK (sections 2.1-2.2),
the pinocchio whole-body model, ZMP and support polygon, torques, actuator model."""

from .errors import GaitdeckError, InputError, ProfileError, UnreachablePoseError
from .leg_fk import foot_pose_in_hip, leg_frames_in_hip
from .leg_ik import IKSolution, solve_leg_ik
from .profile import JOINTS, LEGS, RobotProfile, default_profile, load_profile
from .robot_model import RobotModel, urdf_from_profile

__all__ = [
    "GaitdeckError", "IKSolution", "InputError", "JOINTS", "LEGS", "ProfileError", "RobotModel", "RobotProfile",
    "UnreachablePoseError", "default_profile", "foot_pose_in_hip", "leg_frames_in_hip", "load_profile",
    "solve_leg_ik", "urdf_from_profile",
]
