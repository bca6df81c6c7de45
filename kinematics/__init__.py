"""The robot: profile (Tables 2.1, 5.1, 5.2, section 6.2), leg FK / IK (sections 2.1-2.2),
the pinocchio whole-body model, ZMP and support polygon, torques, actuator model.

Public names load on first use, so ``gaitdeck.kinematics.errors`` stays light (no pinocchio).
"""

from .lazy_exports import lazy_getattr

_EXPORTS = {
    "GaitdeckError": "errors", "InputError": "errors", "ProfileError": "errors", "UnreachablePoseError": "errors",
    "foot_pose_in_hip": "leg_fk", "leg_frames_in_hip": "leg_fk", "IKSolution": "leg_ik", "solve_leg_ik": "leg_ik",
    "JOINTS": "profile", "LEGS": "profile", "RobotProfile": "profile", "default_profile": "profile",
    "load_profile": "profile", "RobotModel": "robot_model", "urdf_from_profile": "robot_model",
}
__all__ = sorted(_EXPORTS)

__getattr__ = lazy_getattr(__name__, _EXPORTS)
