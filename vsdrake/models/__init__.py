"""The cell described: the Scene schema (:mod:`vsdrake.models.scene`, scene YAML into typed dataclasses) and
the model generators: IRB 4600 URDF, ZED 2, screwdriver, markers, cell.

The generator functions are pure numpy and return model text;
``python -m vsdrake.models.generate`` writes the committed files in
``models/``. The ``add_*`` loaders (Drake) live in :mod:`vsdrake.diagrams.loading`.
"""

from vsdrake.models.cell import (  # noqa: F401
    GREEN,
    PLATE_TOP,
    RED,
    cell_sdf,
    reference_marker_centers,
    reference_markers_sdf,
    screwdriver_sdf,
    tool_marker_positions,
    zed2_sdf,
)
from vsdrake.models.irb4600 import (  # noqa: F401
    ABB_ORANGE,
    IRB4600_ACTUATOR,
    IRB4600_INERTIA,
    LENGTH_NAMES,
    ActuatorParameters,
    InertialParameters,
    ModelError,
    irb4600_urdf,
    link_frame_offsets,
    link_spatial_inertias,
    nearest_valid_principal_moments,
    scaled_parameters,
    validate_robot_parameters,
)
