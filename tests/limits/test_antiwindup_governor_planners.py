"""Conditioning (Hanus), the reference governor (ruckig) and the feedforward planners (ruckig, Toppra)."""

from __future__ import annotations

import numpy as np
import pytest

from vsdrake.control.adaptive import AdaptiveYoulaLaw
from vsdrake.control.antiwindup import conditioned_matrices, conditioned_zeros
from vsdrake.control.governor import OnlineTrajectory
from vsdrake.errors import InvalidArgumentError
from vsdrake.models.limits import IRB4600_LIMITS as L
from vsdrake.models.limits import JERK_RISE_S, PLANNING_MARGIN
from vsdrake.systems.feedforward import plan_feedforward


def _tf_at(A, B, C, D, s):
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


def test_conditioned_controller_is_the_controller_when_nothing_saturates():
    from vsdrake.diagrams.inner_loop import inner_controller

    gc = inner_controller(0.01, 1)
    A, B, C, D = conditioned_matrices(gc.A(), gc.B(), gc.C(), gc.D())
    for s in (1j, 10j, 100j, 1000j, 5.0):
        np.testing.assert_allclose(_tf_at(A, B[:, :1], C, D[:, :1], s), _tf_at(gc.A(), gc.B(), gc.C(), gc.D(), s))
    # its correction path has no feedthrough (no algebraic loop through the saturation)
    assert np.all(D[:, 1:] == 0)


def test_conditioned_state_dynamics_are_the_controllers_zeros():
    """Saturated, x' = (A - B D^-1 C) x + ...: the inner Gc's zero -1/(3 tau) (stable: it cannot wind up)."""
    from vsdrake.diagrams.inner_loop import inner_controller

    gc = inner_controller(0.01, 1)
    np.testing.assert_allclose(conditioned_zeros(gc.A(), gc.B(), gc.C(), gc.D()), [-1 / 0.03])
    # the outer C(z) of chapter 6 (ZOH at 2 ms): its zeros inside the unit circle for every zeta
    for zeta in (0.5, 1.0, 1.5, 2.5):
        A, B, C, D = AdaptiveYoulaLaw(zeta=zeta).filter_siso
        assert np.all(np.abs(conditioned_zeros(A, B, C, D)) < 1)


def test_conditioning_needs_a_biproper_controller():
    with pytest.raises(InvalidArgumentError, match="biproper"):
        conditioned_matrices([[-1.0]], [[1.0]], [[1.0]], [[0.0]])


def test_governor_reaches_the_command_within_its_bounds_and_keeps_the_direction():
    a_max = PLANNING_MARGIN * L.acceleration
    v_max = PLANNING_MARGIN * L.speed
    otg = OnlineTrajectory(v_max, a_max, a_max / JERK_RISE_S, 0.001)
    p, v, a = np.zeros(6), np.zeros(6), np.zeros(6)
    target = np.deg2rad([30, 60, -45, 15, 45, 90])
    path = []
    for _ in range(3000):
        p, v, a = otg.step(p, v, a, target)
        path.append(p)
        assert np.all(np.abs(v) <= v_max * (1 + 1e-9)) and np.all(np.abs(a) <= a_max * (1 + 1e-9))
    np.testing.assert_allclose(p, target, atol=1e-12)
    # phase-synchronised: every sample lies on the straight joint-space line to the target
    path = np.array(path)
    s = path @ target / (target @ target)
    np.testing.assert_allclose(path, np.outer(s, target), atol=1e-9)
    otg.release()


@pytest.fixture(scope="module")
def tool_move():
    from vsdrake.diagrams.inner_loop import controller_model
    from vsdrake.diagrams.tool_system import build_tool_system
    from vsdrake.scenarios.mimo import tool_scenario

    dut = build_tool_system(tool_scenario("tool-scenario-1"))
    return dut.q_T_start, dut.q_T_target, controller_model(dut.scene)


@pytest.mark.parametrize("planner", ["ruckig", "toppra"])
def test_planned_moves_start_and_end_at_rest_within_the_bounds(planner, tool_move):
    q0, q1, plant = tool_move
    move = plan_feedforward(q0, q1, L, planner=planner, plant=plant, rows=np.arange(6, 12), q_other=np.zeros(12))
    t = np.linspace(0.0, move.duration, 2001)
    q, v, acc = move.sample(t)
    np.testing.assert_allclose(q[0], q0, atol=1e-12)
    np.testing.assert_allclose(q[-1], q1, atol=1e-9)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-9)
    assert np.all(np.abs(v) <= PLANNING_MARGIN * L.speed * (1 + 1e-3))
    # the plan samples into a cubic Hermite at 1 ms; Toppra's bang-bang acceleration overshoots there by < 10 %
    assert np.all(np.abs(acc) <= PLANNING_MARGIN * L.acceleration * 1.1)
    # the joint-space straight line (the path T_forward's step takes)
    d = q1 - q0
    s = (q - q0) @ d / (d @ d)
    np.testing.assert_allclose(q, q0 + np.outer(s, d), atol=1e-9)


def test_toppra_is_at_least_as_fast_as_the_jerk_limited_plan(tool_move):
    """Toppra is time-optimal under the speed/acceleration bounds; ruckig adds a jerk bound: never faster."""
    q0, q1, plant = tool_move
    kw = dict(plant=plant, rows=np.arange(6, 12), q_other=np.zeros(12))
    t_toppra = plan_feedforward(q0, q1, L, planner="toppra", **kw).duration
    t_ruckig = plan_feedforward(q0, q1, L, planner="ruckig").duration
    assert t_toppra <= t_ruckig * 1.001


def test_planner_refuses_bad_input():
    with pytest.raises(InvalidArgumentError, match="planner must be one of"):
        plan_feedforward(np.zeros(6), np.ones(6), L, planner="linear")
    with pytest.raises(InvalidArgumentError, match="6 joint angles"):
        plan_feedforward(np.zeros(5), np.ones(5), L)
