"""The generated IRB 4600 model: kinematics, inertia, actuators, files, validation."""

import re

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from vsdrake.config import ConfigError
from vsdrake.diagrams.loading import add_irb4600, add_model_from_string, as_rigid_transform
from vsdrake.diagrams.scene import add_cell
from vsdrake.kinematics import (
    IRB4600,
    JOINT_LIMITS,
    RobotParameters,
    forward_kinematics,
    geometric_jacobian,
    link_transforms,
)
from vsdrake.models import (
    IRB4600_ACTUATOR,
    IRB4600_INERTIA,
    ActuatorParameters,
    InertialParameters,
    ModelError,
    generate,
    irb4600_urdf,
    nearest_valid_principal_moments,
    scaled_parameters,
)
from vsdrake.models.cell import cell_sdf, screwdriver_sdf, zed2_sdf
from vsdrake.models.scene import Scene, ToolConfig, load_scene

N_RANDOM = 120


def _standalone(**kwargs):
    """A finalized continuous plant holding one IRB 4600 welded at the origin."""
    plant = MultibodyPlant(0.0)
    instance = add_irb4600(plant, name="robot", **kwargs)
    plant.Finalize()
    return plant, instance, plant.CreateDefaultContext()


def _random_q(rng, n=N_RANDOM):
    return rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], size=(n, 6))


@pytest.fixture(scope="module")
def cell():
    scene = load_scene()
    plant, _, handles = add_cell(DiagramBuilder(), scene, time_step=0.0)
    return scene, plant, handles, plant.CreateDefaultContext()


@pytest.fixture(scope="module")
def robot():
    return _standalone()


# -- kinematics --------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["camera_robot", "tool_robot"])
def test_ee_pose_equals_forward_kinematics(cell, which):
    scene, plant, handles, context = cell
    instance = getattr(handles, which)
    dut = getattr(handles, f"{which}_ee")
    X_WB = np.eye(4) if which == "camera_robot" else scene.X_VT
    rng = np.random.default_rng(7)
    for q in _random_q(rng):
        plant.SetPositions(context, instance, q)
        # Tolerance 1e-9: the ee frame is D-H frame 6 exactly (round-off is ~1e-14).
        assert_allclose(dut.CalcPoseInWorld(context).GetAsMatrix4(), X_WB @ forward_kinematics(q), atol=1e-9)


@pytest.mark.parametrize("which", ["camera_robot", "tool_robot"])
def test_ee_jacobian_equals_geometric_jacobian(cell, which):
    scene, plant, handles, context = cell
    instance = getattr(handles, which)
    ee = getattr(handles, f"{which}_ee")
    R_WB = np.eye(3) if which == "camera_robot" else scene.X_VT[:3, :3]
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)]
    cols = [j.velocity_start() for j in joints if j.num_velocities() == 1]
    assert len(cols) == 6
    W = plant.world_frame()
    rng = np.random.default_rng(8)
    for q in _random_q(rng, 100):
        plant.SetPositions(context, instance, q)
        J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kQDot, ee, [0, 0, 0], W, W)[:, cols]
        dut = np.vstack([J[3:], J[:3]])  # Drake [w; v] -> eq. (3.87) [v; w]
        expected = np.kron(np.eye(2), R_WB) @ geometric_jacobian(q)
        assert_allclose(dut, expected, atol=1e-9)


def test_perturbed_model_from_string_follows_its_parameters():
    params = IRB4600.scaled(L2=1.1, Lt=0.9)
    plant, instance, context = _standalone(params=params)
    ee = plant.GetFrameByName("ee", instance)
    rng = np.random.default_rng(9)
    for q in _random_q(rng, 20):
        plant.SetPositions(context, instance, q)
        assert_allclose(ee.CalcPoseInWorld(context).GetAsMatrix4(), forward_kinematics(q, params), atol=1e-9)


def test_dh_frames_are_the_dh_table_frames(robot):
    plant, instance, context = robot
    q = np.deg2rad([30, 60, -45, 15, 45, 90])
    plant.SetPositions(context, instance, q)
    X = link_transforms(q)
    for i in range(1, 7):
        dut = plant.GetFrameByName(f"dh{i}", instance).CalcPoseInWorld(context).GetAsMatrix4()
        assert_allclose(dut, X[i], atol=1e-12)


# -- inertia (Table A.1) ------------------------------------------------------------------
def test_nearest_valid_principal_moments_table_a1():
    # Single violated inequality I_y > I_x + I_z: I - (e/3)(-1, 1, -1), e = I_y - I_x - I_z.
    assert_allclose(nearest_valid_principal_moments([0.066, 0.086, 0.0125]), [0.0685, 0.0835, 0.015], atol=1e-15)
    assert_allclose(nearest_valid_principal_moments([0.0, 0.35, 0.0]), [0.35 / 3, 0.7 / 3, 0.35 / 3], atol=1e-15)
    for valid in IRB4600_INERTIA.moments[1], IRB4600_INERTIA.moments[3:]:
        for I in np.atleast_2d(valid):
            assert np.array_equal(nearest_valid_principal_moments(I), I)


def test_nearest_valid_principal_moments_is_the_projection():
    # Optimality of a projection onto the cone K = cone{g_k}: x in K, (y - x).x = 0, (y - x).g_k <= 0.
    generators = np.array([[0, 1, 1], [1, 0, 1], [1, 1, 0]], float)
    A = np.array([[-1, 1, 1], [1, -1, 1], [1, 1, -1]], float)
    rng = np.random.default_rng(3)
    for y in rng.normal(size=(2000, 3)):
        x = nearest_valid_principal_moments(y)
        assert np.all(A @ x >= -1e-12)
        r = y - x
        assert abs(r @ x) < 1e-12
        assert np.all(generators @ r <= 1e-12)


@pytest.mark.parametrize("bad", [[1.0, 2.0], [np.nan, 0, 0], "abc"])
def test_nearest_valid_principal_moments_rejects_bad_input(bad):
    with pytest.raises(ModelError, match="three finite numbers"):
        nearest_valid_principal_moments(bad)


def test_every_body_inertia_is_physically_valid(robot):
    plant, instance, _ = robot
    for index in plant.GetBodyIndices(instance):
        M = plant.get_body(index).default_spatial_inertia()
        assert M.IsPhysicallyValid()
        assert M.Shift(M.get_com()).CalcRotationalInertia().CouldBePhysicallyValid()


def test_masses_coms_and_moments_follow_table_a1(robot):
    plant, instance, context = robot
    q = np.deg2rad([20, 40, -30, 50, -60, 70])
    plant.SetPositions(context, instance, q)
    X_0i = link_transforms(q)
    moments = {1: [0.35 / 3, 0.7 / 3, 0.35 / 3], 3: [0.0685, 0.0835, 0.015]}  # projected (docs/errata.md D1)
    for i in range(1, 7):
        body = plant.GetBodyByName(f"link{i}", instance)
        assert body.default_mass() == IRB4600_INERTIA.masses[i - 1]
        X_WB = body.body_frame().CalcPoseInWorld(context)
        # COM C_i is given in D-H frame i (Table A.1): p_W = X_0i C_i.
        C_i = np.append(IRB4600_INERTIA.coms[i - 1], 1.0)
        assert_allclose(X_WB.multiply(body.default_com()), (X_0i[i] @ C_i)[:3], atol=1e-12)
        # Principal axes are D-H frame i's: I_W = R_0i diag(I) R_0i^T about the COM.
        M = body.default_spatial_inertia()
        I_B = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        R_WB = X_WB.rotation().matrix()
        I = moments.get(i, IRB4600_INERTIA.moments[i - 1])
        R_0i = X_0i[i][:3, :3]
        assert_allclose(R_WB @ I_B @ R_WB.T, R_0i @ np.diag(I) @ R_0i.T, atol=1e-12)


def test_link6_com_is_kept_as_printed():
    # Table A.1 prints C6 = (0, 0.675, 0) m; kept (docs/errata.md D2) and noted in the file.
    assert IRB4600_INERTIA.coms[5] == (0.0, 0.675, 0.0)
    assert "0.675" in irb4600_urdf() and "0.0675" in irb4600_urdf()


# -- actuators and joints (Tables A.2, A.4, eq. 3.112) --------------------------------------------
def test_reflected_inertia_is_added_to_the_mass_matrix(robot):
    plant, instance, context = robot
    bare, bare_instance, bare_context = _standalone(reflected_inertia=False)
    expected = 0.14847 * 200.0**2
    assert IRB4600_ACTUATOR.reflected_inertia == pytest.approx(expected, rel=1e-15)
    rng = np.random.default_rng(11)
    for q in _random_q(rng, 5):
        plant.SetPositions(context, q)
        bare.SetPositions(bare_context, q)
        dut = plant.CalcMassMatrix(context) - bare.CalcMassMatrix(bare_context)
        assert_allclose(dut, expected * np.eye(6), rtol=0, atol=1e-6 * expected)


def test_actuators_joint_limits_and_damping(robot):
    plant, instance, _ = robot
    B = 0.06 + 0.0674**2 / 0.03  # eq. (3.111)
    assert IRB4600_ACTUATOR.joint_damping == pytest.approx(B * 200**2, rel=1e-15)
    assert IRB4600_ACTUATOR.joint_damping == pytest.approx(8457.0, abs=0.1)
    assert IRB4600_ACTUATOR.K_b == pytest.approx(0.0668451, rel=1e-6)  # 7 mV/rpm in V s/rad
    assert plant.num_actuators() == 6
    for i in range(6):
        joint = plant.GetJointByName(f"joint{i + 1}", instance)
        assert_allclose(joint.position_lower_limits(), [JOINT_LIMITS[i, 0]], rtol=1e-14)
        assert_allclose(joint.position_upper_limits(), [JOINT_LIMITS[i, 1]], rtol=1e-14)
        assert joint.default_damping() == pytest.approx(B * 200**2, rel=1e-14)
        actuator = plant.GetJointActuatorByName(f"joint{i + 1}_motor", instance)
        assert actuator.joint().name() == joint.name()
        assert actuator.default_rotor_inertia() == pytest.approx(0.14847, rel=1e-15)
        assert actuator.default_gear_ratio() == 200.0
        assert actuator.effort_limit() == np.inf
    table_a2 = [[-180, 180], [-90, 150], [-180, 75], [-400, 400], [-125, 120], [-400, 400]]
    assert_allclose(np.rad2deg(JOINT_LIMITS), table_a2)


# -- files ---------------------------------------------------------------------------------------
def test_committed_model_files_equal_a_fresh_generation():
    stale = generate.stale_models()
    assert not stale, f"run `python -m vsdrake.models.generate`; stale: {stale}"


def test_generator_writes_and_checks(tmp_path, capsys):
    assert generate.main(["--out-dir", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(generate.generated_models())
    assert generate.main(["--out-dir", str(tmp_path), "--check"]) == 0
    (tmp_path / "zed2.sdf").write_text("edited")
    assert generate.main(["--out-dir", str(tmp_path), "--check"]) == 1
    assert "zed2.sdf" in capsys.readouterr().out


def test_generator_prints_a_perturbed_robot(capsys):
    assert generate.main(["--robot", "--scale", "L2=1.1", "--name", "perturbed"]) == 0
    text = capsys.readouterr().out
    assert text == irb4600_urdf(IRB4600.scaled(L2=1.1), name="perturbed")
    assert 'name="perturbed"' in text and "L2=0.99" in text


# -- bad input -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv, match",
    [
        (["--robot", "--scale", "L7=1.1"], r"unknown robot length name 'L7'; valid names are \['a1', 'L1'"),
        (["--robot", "--scale", "L2"], "NAME=FACTOR"),
        (["--robot", "--scale", "L2=abc"], "must be a number"),
        (["--robot", "--scale", "L2=-1"], "finite positive"),
        (["--scale", "L2=1.1"], "only applies with --robot"),
        (["--robot", "--name", "two words"], "robot name"),
    ],
)
def test_generator_cli_rejects_bad_input(argv, match, capsys):
    with pytest.raises(SystemExit) as e:
        generate.main(argv)
    assert e.value.code == 2
    assert re.search(match, capsys.readouterr().err)


def test_scaled_parameters_rejects_unknown_length():
    with pytest.raises(ModelError, match=r"unknown robot length name\(s\) \['L7'\]; valid names are"):
        scaled_parameters({"L7": 1.1})
    assert scaled_parameters({"L2": 1.1}).L2 == pytest.approx(0.99)


@pytest.mark.parametrize(
    "params, match",
    [
        (RobotParameters(L2=-0.9), "L2 must be > 0 m"),
        (RobotParameters(L4=0.0), "L4 must be > 0 m"),
        (RobotParameters(a1=-0.1), "a1 must be >= 0 m"),
        (RobotParameters(Lt=float("nan")), "Lt must be finite"),
        (RobotParameters(joint_limits=JOINT_LIMITS[::-1, ::-1].copy()), "joint 1 limits must satisfy lower < upper"),
        (RobotParameters(joint_limits=np.zeros((5, 2))), r"\(6, 2\)"),
    ],
)
def test_urdf_generator_rejects_bad_parameters(params, match):
    with pytest.raises(ModelError, match=match):
        irb4600_urdf(params)


def test_urdf_generator_rejects_bad_name_and_data():
    with pytest.raises(ModelError, match="robot name"):
        irb4600_urdf(name="")
    with pytest.raises(ModelError, match="masses must be six finite positive"):
        InertialParameters(masses=(1, 2, 3, 4, 5, 0))
    with pytest.raises(ModelError, match="moments must be >= 0"):
        InertialParameters(moments=((-1, 0, 0),) + IRB4600_INERTIA.moments[1:])
    with pytest.raises(ModelError, match="ActuatorParameters.N must be a finite positive"):
        ActuatorParameters(N=0)
    with pytest.raises(ModelError, match="must be a RobotParameters"):
        irb4600_urdf({"L2": 0.9})


def test_rig_generators_reject_bad_input():
    with pytest.raises(ModelError, match="does not fit"):
        zed2_sdf(baseline=0.2)
    with pytest.raises(ModelError, match="baseline must be a finite positive"):
        zed2_sdf(baseline=-0.12)
    with pytest.raises(ModelError, match="marker_diameter must be a finite positive"):
        screwdriver_sdf(ToolConfig(), marker_diameter=0.0)
    with pytest.raises(ModelError, match="bolt z must be 0"):
        cell_sdf(Scene(bolt=[2.83, 0.0, 0.1]))
    with pytest.raises(ModelError, match="scene must be a Scene"):
        cell_sdf({"L_VT": 4.2})
    # Scene-level validation (vsdrake.models.scene) stops a non-positive L_VT first.
    with pytest.raises(ConfigError, match="L_VT must be > 0"):
        Scene(L_VT=0.0)


def test_loaders_reject_bad_input():
    plant = MultibodyPlant(0.0)
    add_irb4600(plant, name="robot")
    with pytest.raises(ModelError, match="already has a model instance named 'robot'"):
        add_irb4600(plant, name="robot")
    with pytest.raises(ModelError, match="last row"):
        as_rigid_transform(np.ones((4, 4)))
    with pytest.raises(ModelError, match="proper rotation"):
        as_rigid_transform(np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ModelError, match="4x4"):
        as_rigid_transform(np.eye(3))
    with pytest.raises(ModelError, match="already has a model instance"):
        add_model_from_string(plant, zed2_sdf(), "sdf", name="robot")
