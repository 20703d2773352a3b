"""IK feedforward system: Table 3.2 selection, continuity, unreachable targets."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from vsdrake.kinematics import UnreachablePoseError, forward_kinematics
from vsdrake.systems import IkFeedforward


def test_q_ff_reproduces_the_target_pose():
    q_target = np.deg2rad([30, 60, -45, 15, 45, 90])
    dut = IkFeedforward(np.zeros(6), period=0.01)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("target_pose").FixValue(context, RigidTransform(forward_kinematics(q_target)))
    sim = Simulator(dut, context)
    sim.AdvanceTo(0.02)
    assert_allclose(dut.GetOutputPort("q_ff").Eval(context), q_target, atol=1e-9)


def test_continuity_keeps_the_branch_of_q_prev():
    # Start on the right-below branch: the feedforward stays there (nearest q_prev), not on
    # the Table 3.2 default right-above branch.
    from vsdrake.kinematics import ik_branches

    X = forward_kinematics(np.deg2rad([20, 40, 0, 40, 50, 60]))
    below = ik_branches(X)[2]
    assert np.all(np.isfinite(below))
    dut = IkFeedforward(below + 0.01)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("target_pose").FixValue(context, RigidTransform(X))
    Simulator(dut, context).AdvanceTo(0.05)
    assert_allclose(dut.GetOutputPort("q_ff").Eval(context), below, atol=1e-9)


def test_unreachable_target_raises():
    dut = IkFeedforward(np.zeros(6))
    context = dut.CreateDefaultContext()
    dut.GetInputPort("target_pose").FixValue(context, RigidTransform([3.0, 0.0, 1.0]))
    with pytest.raises(UnreachablePoseError, match="outside the workspace"):
        Simulator(dut, context).AdvanceTo(0.02)


def test_bad_arguments():
    with pytest.raises(ValueError, match="period must be > 0"):
        IkFeedforward(np.zeros(6), period=0.0)
    with pytest.raises(ValueError, match="shape"):
        IkFeedforward(np.zeros(5))
