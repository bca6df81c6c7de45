"""Reference helpers built only from pinocchio's own API (shared by the kinematics tests)."""

import numpy as np
import pinocchio as pin

from gaitdeck.kinematics.profile import JOINTS, LEGS


def pin_configuration(model, pelvis, q_legs_k):
    """A pinocchio q built with pinocchio's own SE3 -> (xyz, quaternion) and joint-name lookups."""
    q = np.zeros(model.nq)
    q[:7] = pin.SE3ToXYZQUAT(pin.SE3(pelvis[:3, :3].copy(), pelvis[:3, 3].copy()))
    for li, leg in enumerate(LEGS):
        for j, joint in enumerate(JOINTS):
            q[model.joints[model.getJointId(f"{leg}_{joint}")].idx_q] = q_legs_k[li, j]
    return q
