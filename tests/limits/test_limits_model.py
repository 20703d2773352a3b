"""The ``limits: irb4600`` model (docs/limits.md): every estimate recomputed independently, and the drive's laws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vsdrake.config import ConfigError, from_dict
from vsdrake.models.irb4600 import IRB4600_ACTUATOR as A
from vsdrake.models.limits import (
    IRB4600_GRAVITY_TORQUE_NM,
    IRB4600_LIMITS,
    IRB4600_MAX_INERTIA_KGM2,
    IRB4600_RATED_PAYLOAD_KG,
    JointLimits,
    LimitsError,
    LimitsSpec,
    continuous_torque,
    limit_fractions,
    resolve_limits,
    saturate_motor,
)

L = IRB4600_LIMITS
K = A.K_m * A.N  # joint torque per amp, and back-emf per joint rad/s (SI: K_b = K_m, as the plant's damping)


@pytest.fixture(scope="module")
def rated_payload_arm():
    """One IRB 4600 with the rated payload (45 kg) at its ee frame, from the project's own URDF."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import SpatialInertia

    from vsdrake.diagrams.loading import add_irb4600

    plant = MultibodyPlant(0.0)
    arm = add_irb4600(plant, name="arm")
    body = plant.AddRigidBody("payload", arm, SpatialInertia.SolidSphereWithMass(IRB4600_RATED_PAYLOAD_KG, 0.05))
    plant.WeldFrames(plant.GetFrameByName("ee", arm), body.body_frame(), RigidTransform())
    plant.Finalize()
    return plant


def test_gravity_and_inertia_estimates_are_the_plants_worst_case(rated_payload_arm):
    """IRB4600_GRAVITY_TORQUE_NM / IRB4600_MAX_INERTIA_KGM2 are the maxima over the Table A.2 ranges (a grid)."""
    from vsdrake.kinematics import JOINT_LIMITS

    plant = rated_payload_arm
    ctx = plant.CreateDefaultContext()
    lo, hi = JOINT_LIMITS.T
    g_max, m_max = np.zeros(6), np.zeros(6)
    for q2 in np.linspace(lo[1], hi[1], 41):
        for q3 in np.linspace(lo[2], hi[2], 41):
            for q5 in np.linspace(lo[4], hi[4], 21):
                plant.SetPositions(ctx, [0.0, q2, q3, 0.0, q5, 0.0])
                g_max = np.maximum(g_max, np.abs(plant.CalcGravityGeneralizedForces(ctx)))
    for q2 in np.linspace(lo[1], hi[1], 21):
        for q3 in np.linspace(lo[2], hi[2], 21):
            for q5 in np.linspace(lo[4], hi[4], 11):
                for q4 in (0.0, math.pi / 2):
                    plant.SetPositions(ctx, [0.0, q2, q3, q4, q5, 0.0])
                    m_max = np.maximum(m_max, np.diag(plant.CalcMassMatrix(ctx)))
    # printed to 0.1 N m / 0.1 kg m^2
    np.testing.assert_allclose(g_max, IRB4600_GRAVITY_TORQUE_NM, atol=0.06)
    np.testing.assert_allclose(m_max, IRB4600_MAX_INERTIA_KGM2, atol=0.06)
    # the rotor dominates: J_m N^2 of Table A.4 is the floor of every diagonal entry
    assert np.all(m_max >= A.J_m * A.N**2)


def test_the_derived_ratings_follow_from_their_stated_rules():
    speed = np.deg2rad([175, 175, 175, 250, 250, 360])
    np.testing.assert_allclose(L.speed, speed)
    tau_cont = np.asarray(IRB4600_GRAVITY_TORQUE_NM) + 0.06 * 200**2 * speed  # gravity + B_m N^2 omega_max
    np.testing.assert_allclose(continuous_torque(), tau_cont)
    assert np.argmax(tau_cont) == 5  # axis 6 at 360 deg/s sizes the common motor
    i_peak = 3.0 * tau_cont.max() / (0.0674 * 200)
    np.testing.assert_allclose(L.current, i_peak)
    np.testing.assert_allclose(L.torque, 0.0674 * 200 * i_peak)
    np.testing.assert_allclose(L.voltage, 0.0674 * 200 * speed.max() + 0.03 * i_peak)
    np.testing.assert_allclose(L.acceleration, (L.torque - tau_cont) / np.asarray(IRB4600_MAX_INERTIA_KGM2))
    # the round numbers docs/limits.md quotes
    assert L.torque[0] == pytest.approx(45258.7, abs=0.1)
    assert L.current[0] == pytest.approx(3357.5, abs=0.1)
    assert L.voltage[0] == pytest.approx(185.42, abs=0.01)


def test_unsaturated_commands_pass_through_exactly():
    rng = np.random.default_rng(0)
    q_dot = rng.uniform(-0.5, 0.5, (200, 6)) * L.speed
    # electrical torques within 90 % of the limit
    torque = rng.uniform(-0.9, 0.9, (200, 6)) * L.torque
    u_cmd = torque + K**2 / A.R * q_dot
    for uc, qd in zip(u_cmd, q_dot):
        u, V, i, active = saturate_motor(uc, qd, L)
        assert not active.any()
        np.testing.assert_array_equal(u, uc)
        np.testing.assert_allclose(K * i, uc - K**2 / A.R * qd, rtol=1e-12, atol=1e-6)


def test_saturated_commands_obey_the_current_speed_and_voltage_laws():
    rng = np.random.default_rng(1)
    for _ in range(500):
        q_dot = rng.uniform(-1.3, 1.3, 6) * L.speed
        u_cmd = rng.normal(0, 1e6, 6)
        u, V, i, active = saturate_motor(u_cmd, q_dot, L)
        assert np.all(np.abs(i) <= L.current * (1 + 1e-12))
        assert np.all(np.abs(V) <= L.voltage * (1 + 1e-12))
        np.testing.assert_allclose(u, K * V / A.R)  # u = N K_m V / R (eq. 3.112)
        np.testing.assert_allclose(V, A.R * i + K * q_dot, rtol=1e-9, atol=1e-9)
        beyond = np.abs(q_dot) > L.speed
        # the speed supervision brakes above the axis speed: the current opposes the motion
        assert np.all(i[beyond] * np.sign(q_dot[beyond]) <= 1e-9)


def test_limit_fractions_match_the_definitions():
    q_dot = np.array([[0.5 * L.speed[0], 0, 0, 0, 0, 0]])
    u = np.array([[K**2 / A.R * q_dot[0, 0] + 0.25 * L.torque[0], 0, 0, 0, 0, 0]])
    f = limit_fractions(q_dot, u, L)
    assert f["speed"][0] == pytest.approx(0.5)
    assert f["torque"][0] == pytest.approx(0.25)
    V = A.R * u[0, 0] / K
    assert f["voltage"][0] == pytest.approx(V / L.voltage[0])
    both = limit_fractions(np.tile(q_dot, 2), np.tile(u, 2), L)  # two arms: the limits repeat
    assert both["torque"][6] == pytest.approx(0.25)


def test_limits_yaml_block():
    assert resolve_limits("ideal") is None and resolve_limits(None) is None
    assert resolve_limits("irb4600") is L
    spec = LimitsSpec(preset="irb4600", torque_nm=20000.0, speed_deg_s=[90, 90, 90, 120, 120, 180])
    lim = resolve_limits(spec)
    np.testing.assert_allclose(lim.torque, 20000.0)
    np.testing.assert_allclose(np.rad2deg(lim.speed), [90, 90, 90, 120, 120, 180])
    np.testing.assert_allclose(lim.voltage, L.voltage)  # not overridden
    assert lim.name == "irb4600 (overridden)"
    # the acceleration follows the changed ratings by the preset's rule
    needed = np.asarray(IRB4600_GRAVITY_TORQUE_NM) + 0.06 * 200**2 * lim.speed
    np.testing.assert_allclose(lim.acceleration, (20000.0 - needed) / np.asarray(IRB4600_MAX_INERTIA_KGM2))
    with pytest.raises(LimitsError, match=r"cannot hold the rated payload at the axis speed"):
        resolve_limits(LimitsSpec(torque_nm=5000.0))
    # through the typed loader, as a scenario's `limits:` field is read
    from vsdrake.diagrams.tool_system import ToolScenario

    cfg = from_dict(ToolScenario, {"q_start_deg": [0] * 6, "limits": {"preset": "irb4600", "voltage_v": 150}})
    assert isinstance(cfg.limits, LimitsSpec) and cfg.limits.voltage_v == 150
    with pytest.raises(ConfigError, match="voltage_vv"):
        from_dict(ToolScenario, {"q_start_deg": [0] * 6, "limits": {"voltage_vv": 150}})


def test_an_unknown_preset_says_what_is_valid():
    with pytest.raises(LimitsError, match=r"limits must be one of \['ideal', 'irb4600'\]"):
        resolve_limits("irb9999")
    with pytest.raises(LimitsError, match="preset must be one of"):
        LimitsSpec(preset="irb9999")


def test_bad_limit_numbers_are_refused():
    with pytest.raises(LimitsError, match="one number or 6"):
        LimitsSpec(torque_nm=[1.0, 2.0])
    with pytest.raises(LimitsError, match="one number or 6"):
        LimitsSpec(voltage_v="lots")
    with pytest.raises(LimitsError, match="finite positive"):
        LimitsSpec(voltage_v=-5.0)
    with pytest.raises(LimitsError, match="ideal' has no limit"):
        LimitsSpec(preset="ideal", torque_nm=1.0)
    with pytest.raises(LimitsError, match="speed_band"):
        JointLimits(
            name="x",
            speed=np.ones(6),
            torque=np.ones(6),
            current=np.ones(6),
            voltage=np.ones(6),
            speed_band=np.full(6, 2.0),
        )
