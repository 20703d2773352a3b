"""Drake loaders for the generated models (IRB 4600, ZED 2, screwdriver, cell).

Each ``add_*`` function parses one model into a (not yet finalized)
``MultibodyPlant``, welds it where it belongs and returns its
``ModelInstanceIndex``. Models that depend on the scene are parsed from
strings generated in memory; the nominal IRB 4600 is parsed from the committed
``models/irb4600.urdf``.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser

from vsdrake.camera.stereo import ZED2
from vsdrake.kinematics import IRB4600, RobotParameters
from vsdrake.models.cell import cell_sdf, reference_markers_sdf, screwdriver_sdf, zed2_sdf
from vsdrake.models.irb4600 import (
    IRB4600_ACTUATOR,
    IRB4600_INERTIA,
    ActuatorParameters,
    InertialParameters,
    ModelError,
    irb4600_urdf,
)
from vsdrake.resources import data_dir

__all__ = [
    "MODELS_DIR",
    "IRB4600_URDF_PATH",
    "as_rigid_transform",
    "add_model_from_string",
    "add_irb4600",
    "add_zed2",
    "add_screwdriver",
    "add_reference_markers",
    "add_cell_fixtures",
    "is_nominal",
]

#: The repository's ``models/`` folder (committed generated files and scene.yaml).
MODELS_DIR = data_dir("models")
IRB4600_URDF_PATH = MODELS_DIR / "irb4600.urdf"


def as_rigid_transform(X) -> RigidTransform:
    """A ``RigidTransform`` from a RigidTransform, a 4x4 array, or None (identity)."""
    if X is None:
        return RigidTransform()
    if isinstance(X, RigidTransform):
        return X
    X = np.asarray(X, dtype=float)
    if X.shape != (4, 4) or not np.all(np.isfinite(X)):
        raise ModelError(f"a pose must be a RigidTransform or a finite 4x4 matrix; got shape {X.shape}")
    if np.abs(X[3] - [0, 0, 0, 1]).max() > 1e-12:
        raise ModelError("a 4x4 pose must have last row [0, 0, 0, 1]")
    R = X[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
        raise ModelError("a 4x4 pose must have a proper rotation in its upper-left 3x3 block")
    return RigidTransform(X)


def _parser(plant, parser):
    if parser is None:
        return Parser(plant)
    if parser.plant() is not plant:
        raise ModelError("parser belongs to a different MultibodyPlant")
    return parser


def add_model_from_string(plant, text: str, file_type: str, *, name: str, parser=None):
    """Parse one model from ``text`` and name its instance ``name``.

    The document's own model name is replaced by ``name`` after parsing, so
    the same text can be added several times.
    """
    parser = _parser(plant, parser)
    if plant.HasModelInstanceNamed(name):
        raise ModelError(f"the plant already has a model instance named {name!r}")
    renaming = parser.GetAutoRenaming()
    parser.SetAutoRenaming(True)
    try:
        (instance,) = parser.AddModelsFromString(text, file_type)
    finally:
        parser.SetAutoRenaming(renaming)
    plant.RenameModelInstance(instance, name)
    return instance


def is_nominal(params: RobotParameters) -> bool:
    """True if ``params`` equals :data:`IRB4600`, joint limits included."""
    return params == IRB4600 and np.array_equal(np.asarray(params.joint_limits), IRB4600.joint_limits)


def add_irb4600(
    plant,
    parser=None,
    *,
    name: str,
    X_WB=None,
    params: RobotParameters = IRB4600,
    actuator: ActuatorParameters = IRB4600_ACTUATOR,
    inertia: InertialParameters = IRB4600_INERTIA,
    reflected_inertia: bool = True,
):
    """Add an IRB 4600 named ``name`` with ``base_link`` welded to the world at ``X_WB``.

    Parameters
    ----------
    plant : MultibodyPlant
        Not yet finalized.
    parser : Parser, optional
        A parser of ``plant`` (default: a new one).
    name : str
        Model-instance name, e.g. ``"camera_robot"``.
    X_WB : RigidTransform or (4, 4) array, optional
        Pose of the D-H base frame 0 in the world (default identity).
    params, actuator, inertia, reflected_inertia
        Passed to :func:`~vsdrake.models.irb4600.irb4600_urdf`. The nominal
        model is read from ``models/irb4600.urdf``; anything else is generated
        in memory.

    Returns
    -------
    ModelInstanceIndex
    """
    X_WB = as_rigid_transform(X_WB)
    nominal = (
        is_nominal(params)
        and actuator == IRB4600_ACTUATOR
        and inertia == IRB4600_INERTIA
        and reflected_inertia
        and IRB4600_URDF_PATH.is_file()
    )
    if nominal:
        text = IRB4600_URDF_PATH.read_text()
    else:
        text = irb4600_urdf(
            params, name="irb4600", actuator=actuator, inertia=inertia, reflected_inertia=reflected_inertia
        )
    instance = add_model_from_string(plant, text, "urdf", name=name, parser=parser)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", instance), X_WB)
    return instance


def add_zed2(plant, parser=None, *, parent_frame, X_PC=None, name: str = "zed2", baseline: float = ZED2.baseline):
    """Add the ZED 2 and weld its ``camera`` frame C to ``parent_frame`` P at ``X_PC``.

    For the camera robot, P is its ``ee`` frame and X_PC = ``scene.X_EC``
    (eq. 3.120: translation (0, 0, L_CE)).
    """
    instance = add_model_from_string(plant, zed2_sdf(baseline), "sdf", name=name, parser=parser)
    plant.WeldFrames(parent_frame, plant.GetFrameByName("camera", instance), as_rigid_transform(X_PC))
    return instance


def add_screwdriver(
    plant,
    parser=None,
    *,
    parent_frame,
    tool=None,
    third_marker: bool | None = None,
    marker_diameter: float = 0.012,
    name: str = "screwdriver",
):
    """Add the screwdriver and weld its body frame to ``parent_frame`` (the tool robot's ``ee``).

    ``third_marker=None`` follows ``tool.use_third_marker``.
    """
    text = screwdriver_sdf(tool, third_marker=third_marker, marker_diameter=marker_diameter)
    instance = add_model_from_string(plant, text, "sdf", name=name, parser=parser)
    plant.WeldFrames(parent_frame, plant.GetFrameByName("screwdriver", instance), RigidTransform())
    return instance


def add_reference_markers(plant, parser=None, *, scene, name: str = "reference_markers"):
    """Add the static RED reference markers R1..R3 of ``scene`` (welded to the world)."""
    return add_model_from_string(plant, reference_markers_sdf(scene), "sdf", name=name, parser=parser)


def add_cell_fixtures(plant, parser=None, *, scene, name: str = "cell"):
    """Add the static floor, workpiece plate and bolt of ``scene`` (welded to the world)."""
    return add_model_from_string(plant, cell_sdf(scene), "sdf", name=name, parser=parser)
