"""Table A.2's axis working ranges, where vsdrake uses them, and what is ABB's (docs/errata.md K12)."""

import numpy as np
import pytest

from vsdrake.kinematics import JOINT_LIMITS, forward_kinematics, inverse_kinematics
from vsdrake.kinematics.ik import UnreachablePoseError
from vsdrake.models.irb4600 import IRB4600, IRB4600_MAX_SPEED_DEG_S

#: Table A.2 of the dissertation, "ABB IRB 4600 45/2.05 model (axis working range)", as printed
#: (upper, lower) per axis: the working ranges of ABB's product specification for the IRB 4600-45/2.05.
TABLE_A_2_DEG = [(180, -180), (150, -90), (75, -180), (400, -400), (120, -125), (400, -400)]


def test_joint_limits_are_table_a_2():
    np.testing.assert_allclose(np.rad2deg(JOINT_LIMITS), [[lo, hi] for hi, lo in TABLE_A_2_DEG], atol=1e-12)
    assert np.array_equal(IRB4600.joint_limits, JOINT_LIMITS)
    # axes 4 and 6 span more than a turn (+-400 deg): the IK can add or remove 360 deg there
    assert all(hi - lo > 360 for hi, lo in (TABLE_A_2_DEG[3], TABLE_A_2_DEG[5]))
    # the axis speeds are ABB's (product specification), not the dissertation's (which has no speed limit)
    assert IRB4600_MAX_SPEED_DEG_S == (175.0, 175.0, 175.0, 250.0, 250.0, 360.0)


def test_the_plant_carries_table_a_2():
    """The generated URDF's <limit> elements, as Drake reads them (continuous plant: not enforced)."""
    from pydrake.multibody.plant import MultibodyPlant

    from vsdrake.diagrams.loading import add_irb4600

    plant = MultibodyPlant(0.0)
    add_irb4600(plant, name="arm")
    plant.Finalize()
    np.testing.assert_allclose(plant.GetPositionLowerLimits(), JOINT_LIMITS[:, 0], atol=1e-9)
    np.testing.assert_allclose(plant.GetPositionUpperLimits(), JOINT_LIMITS[:, 1], atol=1e-9)


def test_ik_keeps_to_table_a_2():
    """The IK offers solutions inside the ranges only: the pose of Table 7.1's printed joints (q5 = 177.01 deg,
    errata K6) is reachable only outside them, and the error says so."""
    q_printed = np.deg2rad([0.0, 19.16, -22.16, 0.0, 177.01, 0.0])
    with pytest.raises(
        UnreachablePoseError,
        match=r"every IK branch violates the Table A.2 joint limits.*"
        r"q5=177.01 deg not in \[-125, 120\]",
    ):
        inverse_kinematics(forward_kinematics(q_printed))
