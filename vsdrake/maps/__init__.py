"""Camera maps of section 3.6-3.7: Psi/phi, H/hbar and the SISO models."""

from vsdrake.maps.mimo import (  # noqa: F401
    FeatureError,
    ToolModel,
    VisualModel,
    camera_pose,
    camera_pose_from_features,
    h_jacobian,
    h_map,
    hbar,
    phi,
    points_in_camera_visual,
    psi,
    psi_jacobian,
    rigid_registration,
    tool_points_in_camera,
    tool_pose_from_features,
)
from vsdrake.maps.siso import (  # noqa: F401
    SisoDomainError,
    siso_bearing,
    siso_camera_and_tool,
    siso_camera_and_tool_derivative,
    siso_camera_and_tool_inverse,
    siso_camera_on_robot,
    siso_camera_on_robot_derivative,
    siso_camera_on_robot_inverse,
    siso_in_view,
    siso_tool_Q,
)
