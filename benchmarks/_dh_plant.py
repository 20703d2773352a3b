"""A minimal Drake MultibodyPlant of the IRB 4600 built directly from the D-H table.

Used by ``benchmarks/bench_ik.py`` and ``tests/kinematics/test_ik_completeness.py``
as an *independent* model (Drake's own multibody kinematics, not our closed-form
``forward_kinematics``) and as the host of Drake's numerical
``InverseKinematics``.

Construction: body ``link{i}`` carries D-H frame ``i``. D-H link ``i`` is

    X_{i-1,i}(q_i) = Rz(q_i + offset_i) * Tz(d_i) * Tx(a_i) * Rx(alpha_i)

so revolute joint ``i`` (axis z) gets ``X_PF = Rz(offset_i)`` on the parent
(``link{i-1}``, or the world for i = 1) and ``X_CM = (Tz(d_i) Tx(a_i) Rx(alpha_i))^-1``
on the child, giving ``X_PC = X_PF Rz(q_i) X_MC`` exactly as above. The ``ee``
frame is D-H frame 6 (the body frame of ``link6``). Inertias are unit-ish
placeholders: the plant is for kinematics only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions

from vsdrake.kinematics import IRB4600, RobotParameters, dh_table

__all__ = ["DHPlant", "build_dh_plant", "DrakeIK"]


def _fixed_part(a: float, alpha: float, d: float) -> RigidTransform:
    """Tz(d) Tx(a) Rx(alpha) of one D-H row (Tz and Tx commute: translation [a, 0, d])."""
    return RigidTransform(RotationMatrix.MakeXRotation(alpha), [a, 0.0, d])


@dataclass
class DHPlant:
    """A finalized continuous-time plant, its ``ee`` frame and a default context."""

    plant: MultibodyPlant
    ee_frame: object
    joints: list
    context: object

    def forward_kinematics(self, q) -> np.ndarray:
        """X_WE (4x4) from Drake's multibody kinematics."""
        self.plant.SetPositions(self.context, np.asarray(q, dtype=float))
        return self.ee_frame.CalcPoseInWorld(self.context).GetAsMatrix4()


def build_dh_plant(params: RobotParameters = IRB4600, with_limits: bool = True) -> DHPlant:
    """Six revolute joints with the D-H frames of Table 3.1 (world = D-H frame 0)."""
    plant = MultibodyPlant(time_step=0.0)
    inertia = SpatialInertia(mass=1.0, p_PScm_E=np.zeros(3), G_SP_E=UnitInertia.SolidSphere(0.1))
    table = dh_table(params)
    limits = params.joint_limits
    parent = plant.world_body()
    joints = []
    for i in range(6):
        a, alpha, d, offset = table[i]
        body = plant.AddRigidBody(f"link{i + 1}", inertia)
        F = plant.AddFrame(
            FixedOffsetFrame(
                f"joint{i + 1}_parent", parent.body_frame(), RigidTransform(RotationMatrix.MakeZRotation(offset))
            )
        )
        M = plant.AddFrame(
            FixedOffsetFrame(f"joint{i + 1}_child", body.body_frame(), _fixed_part(a, alpha, d).inverse())
        )
        if with_limits:
            joint = RevoluteJoint(f"joint{i + 1}", F, M, [0.0, 0.0, 1.0], limits[i, 0], limits[i, 1])
        else:
            joint = RevoluteJoint(f"joint{i + 1}", F, M, [0.0, 0.0, 1.0])
        joints.append(plant.AddJoint(joint))
        parent = body
    ee = plant.AddFrame(FixedOffsetFrame("ee", parent.body_frame(), RigidTransform()))
    plant.Finalize()
    return DHPlant(plant=plant, ee_frame=ee, joints=joints, context=plant.CreateDefaultContext())


class DrakeIK:
    """Drake ``InverseKinematics`` for a full ``ee`` pose (position and orientation).

    Formulation (the default, ``mode="points"``): three ``AddPositionCost``
    terms pin the ``ee`` origin and the points ``lever*x`` and ``lever*z`` of the
    ``ee`` frame to their targets, i.e. a nonlinear least-squares problem whose
    zero-residual minimum is exactly the target pose; joint limits are bounds.
    SNOPT with ``Major optimality tolerance`` 1e-12 drives the converged FK
    residual to ~1e-13 (max ~2e-12 in our trials). Because the cost is not
    zero-gradient-degenerate at the solution, this converges from ~60 % of
    uniformly random in-limit seeds.

    ``mode="constraints"`` is Drake's textbook formulation,
    ``AddPositionConstraint`` (bounds +-tol) + ``AddOrientationConstraint``
    (``theta_bound=tol``). It is kept for comparison only: the orientation
    constraint is the trace inequality ``tr(R) >= 1 + 2 cos(theta_bound)``,
    whose gradient vanishes at the solution, so SNOPT/IPOPT stop at an
    orientation error of ~1e-5..1e-4 rad and essentially never reach 1e-8.

    Drake's costs cannot be re-targeted in place, so a new
    ``InverseKinematics`` program is built per pose (~0.1 ms, reported
    separately by the benchmark).
    """

    def __init__(
        self,
        dh: DHPlant | None = None,
        *,
        mode: str = "points",
        tol: float = 1e-9,
        lever: float = 0.5,
        solver: str | None = None,
    ):
        if mode not in ("points", "constraints"):
            raise ValueError(f"mode must be 'points' or 'constraints', got {mode!r}")
        self.dh = dh if dh is not None else build_dh_plant()
        self.mode = mode
        self.tol = tol
        self._points = [np.zeros(3), np.array([lever, 0.0, 0.0]), np.array([0.0, 0.0, lever])]
        snopt, ipopt = SnoptSolver(), IpoptSolver()
        if solver is None:
            solver = "snopt" if (snopt.available() and snopt.enabled()) else "ipopt"
        if solver not in ("snopt", "ipopt"):
            raise ValueError(f"solver must be 'snopt' or 'ipopt', got {solver!r}")
        self.solver_name = solver
        self.solver = snopt if solver == "snopt" else ipopt
        self.options = SolverOptions()
        sid = self.solver.solver_id()
        if solver == "snopt":
            self.options.SetOption(sid, "Major optimality tolerance", 1e-12)
            self.options.SetOption(sid, "Major feasibility tolerance", 1e-10)
        else:
            self.options.SetOption(sid, "tol", 1e-12)
            self.options.SetOption(sid, "constr_viol_tol", 1e-10)
            self.options.SetOption(sid, "print_level", 0)

    def build(self, X_WE) -> InverseKinematics:
        """A fresh InverseKinematics program for target ``X_WE`` (4x4)."""
        X = np.asarray(X_WE, dtype=float)
        R, p = X[:3, :3], X[:3, 3]
        plant = self.dh.plant
        W, E = plant.world_frame(), self.dh.ee_frame
        ik = InverseKinematics(plant, with_joint_limits=True)
        if self.mode == "points":
            for p_EQ in self._points:
                ik.AddPositionCost(W, p + R @ p_EQ, E, p_EQ, np.eye(3))
        else:
            ik.AddPositionConstraint(E, np.zeros(3), W, p - self.tol, p + self.tol)
            ik.AddOrientationConstraint(W, RotationMatrix(R), E, RotationMatrix(), self.tol)
        return ik

    def solve_program(self, ik: InverseKinematics, q_seed):
        """Solve a program from :meth:`build`; returns (q, solver reported success)."""
        result = self.solver.Solve(ik.prog(), np.asarray(q_seed, dtype=float), self.options)
        return result.GetSolution(ik.q()), result.is_success()

    def solve(self, X_WE, q_seed):
        """(q, solver reported success) for one target pose from one seed.

        Callers must check the FK residual themselves: a local minimum of the
        least-squares cost is also reported as success by the solver.
        """
        return self.solve_program(self.build(X_WE), q_seed)
