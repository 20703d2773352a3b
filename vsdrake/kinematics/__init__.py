"""Exact kinematics of the ABB IRB 4600 (dissertation sections 3.3-3.5.1)."""

from vsdrake.kinematics.dh import (  # noqa: F401
    IRB4600,
    JOINT_LIMITS,
    InvalidJointError,
    RobotParameters,
    dh_table,
    forward_kinematics,
    geometric_jacobian,
    link_transforms,
    singularity_measure,
    validate_q,
    wrist_center,
)
from vsdrake.kinematics.ik import (  # noqa: F401,E402
    BRANCH_NAMES,
    InvalidPoseError,
    UnreachablePoseError,
    all_ik_solutions,
    fk_residual,
    ik_branches,
    inverse_kinematics,
    wrap_to_pi,
)
