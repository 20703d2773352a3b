"""The chapter-5 SISO cascades as Drake diagrams (Figs. 5.4-5.8, 5.11-5.14).

Every variant has the same skeleton::

    target (v-bar) --(+)--> outer controller --> [nonlinear interface] --(+)--> inner loop --> q --(+ d)--> plant --> v^
                    (-)                                                  ^ feedforward                       |
                     '------------------------- fed-back feature y <----------------------------------------'

* the closed inner joint loop is T_inner = (3 tau s + 1)/(tau s + 1)^3
  (``inner_loop_model_system``, tau_in = 0.01 s), the joint disturbance d is
  added to its output (q~ = q + d, eq. 5.28);
* ``ml``: model linearisation, Gc of eq. 5.55 (visual) / 5.76 (tool);
* ``ml_ff``: the same plus the feedforward: inverse camera model of the
  target (eq. 5.20 inverted / corrected eq. 5.66) through T_forward (eq. 5.22);
* ``fl``: feedback linearisation, Gc of eq. 5.43/5.72 acting on the
  linearised plant 1/s^2 through the nonlinear interface (eq. 5.47) and the
  state transformation (eqs. 5.44-5.46);
* ``fl_ff``: feedback linearisation plus the same feedforward (section 5.4
  says it is unstable; the tests check it).

In the tool loop the fed-back feature comes from a :class:`BumplessSwitch`
between the camera measurement and the :class:`FeatureEstimator` (Fig. 5.11).

Exported ports (all outputs, ``<instance>.<signal>``): ``target.desired_features``,
``camera.image_features`` / ``camera.bearing`` / ``camera.view_margin`` (tool:
``camera_and_tool.*`` and ``camera_and_tool.p_VI``), ``inner_loop.q``,
``inner_loop.q_dot``, ``disturbed_joint.q``, ``outer_controller.q_feedback``,
``feedback.image_features`` (what the controller sees); with feedforward
``feedforward.q_ff``; with feedback linearisation
``nonlinear_interface.disturbance_estimate``; in the tool loop
``switch.active_source``, ``switch.transfer_offset`` and
``estimator.estimated_features``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Demultiplexer, Gain, MatrixGain

from vsdrake.control.feedback_linearization import ToolFLModel, VisualFLModel
from vsdrake.control.youla import (
    ParameterRangeError,
    feedback_linearization_design,
    feedforward_filter,
    model_linearization_tool_design,
    model_linearization_visual_design,
)
from vsdrake.diagrams.inner_loop import inner_controller, inner_feedthrough
from vsdrake.errors import InvalidArgumentError
from vsdrake.maps.siso import siso_bearing, siso_camera_and_tool, siso_camera_on_robot
from vsdrake.models.limits import IRB4600_MAX_INERTIA_KGM2, LimitsSpec, resolve_limits
from vsdrake.systems.feedforward import PlannedFeedforward, plan_feedforward
from vsdrake.systems.inner_loop import SaturatedJoint
from vsdrake.systems.linear import (
    add_conditioned_controller,
    inner_loop_model_system,
    state_transformation_system,
    to_linear_system,
)
from vsdrake.systems.siso import (
    BumplessSwitch,
    FeatureEstimator,
    FeedbackLinearizationInterface,
    SisoCameraAndTool,
    SisoCameraAndToolInverse,
    SisoCameraOnRobot,
    SisoCameraOnRobotInverse,
)

__all__ = [
    "ALPHA_ZED2_DEG",
    "METHODS",
    "DEFAULT_METHODS",
    "DEFAULT_ZETAS",
    "SisoVisualConfig",
    "SisoToolConfig",
    "build_siso_visual",
    "build_siso_tool",
    "outer_controller_design",
]


#: Controller variants (section 5.4): name -> description.
METHODS: dict[str, str] = {
    "ml": "model linearisation, feedback only (Figs. 5.8/5.14, eqs. 5.55/5.76)",
    "ml_ff": "model linearisation + feedforward (Figs. 5.5/5.12, eq. 5.22)",
    "fl": "feedback linearisation (Figs. 5.7/5.13, eqs. 5.29-5.47)",
    "fl_ff": "feedback linearisation + feedforward (section 5.4: 'unstable', not plotted there)",
}
#: The three variants the figures show.
DEFAULT_METHODS = ("ml", "ml_ff", "fl")
#: Six damping ratios: three underdamped, critical, two overdamped (section 5.4).
DEFAULT_ZETAS = (0.3, 0.5, 0.7, 1.0, 1.5, 2.0)
#: The ZED 2's horizontal angle of view, 2 atan(m / 2F) with m = 5.23 mm, F = 2.8 mm (eq. 3.175, Table A.3): the
#: alpha of section 3.7's bounds (eqs. 3.176-3.178: |phi| <= 43.045 deg). Chapter 5 uses 120 deg instead.
ALPHA_ZED2_DEG = math.degrees(2 * math.atan(5.23 / 2 / 2.8))


def _check_common(cfg):
    if not (0 < cfg.alpha_deg < 180):
        raise ParameterRangeError(f"{cfg.name}: alpha_deg must be in (0, 180); got {cfg.alpha_deg}")
    for k in ("F", "tau_in", "omega_n", "duration"):
        v = getattr(cfg, k)
        if not (np.isfinite(v) and v > 0):
            raise ParameterRangeError(f"{cfg.name}: {k} must be a finite number > 0; got {v!r}")
    for k in ("tau_ext", "tau_forward"):
        v = getattr(cfg, k)
        if v is not None and not (np.isfinite(v) and v > 0):
            raise ParameterRangeError(f"{cfg.name}: {k} must be > 0 s or None (default); got {v!r}")
    if not cfg.zetas or any(not (np.isfinite(z) and z > 0) for z in cfg.zetas):
        raise ParameterRangeError(f"{cfg.name}: every zeta must be > 0; got {list(cfg.zetas)}")
    bad = [m for m in cfg.methods if m not in METHODS]
    if bad or not cfg.methods:
        raise ParameterRangeError(f"{cfg.name}: unknown methods {bad}; valid methods: {', '.join(METHODS)}")
    resolve_limits(cfg.limits)  # LimitsError names what is wrong
    if cfg.fl_disturbance not in ("measured", "zero"):
        raise ParameterRangeError(
            f"{cfg.name}: fl_disturbance must be 'measured' or 'zero'; got {cfg.fl_disturbance!r}"
        )


@dataclass(frozen=True, kw_only=True)
class _SisoLoopOptions:
    """The options both SISO cases share (keyword-only; see :class:`SisoVisualConfig`)."""

    description: str = ""
    figure: str = ""
    F: float = 2.8
    #: Angle of view (deg). Chapter 5 (sections 5.4, 5.5) uses 120 deg; section 3.7 derives its view bounds
    #: (eqs. 3.175-3.179) for the ZED 2 of Table A.3, alpha = 2 atan(m / 2F) = 86.09 deg (:data:`ALPHA_ZED2_DEG`),
    #: and with it case 2's phi = alpha/2 = 60 deg is out of view (docs/errata.md S13).
    alpha_deg: float = 120.0
    tau_in: float = 0.01
    omega_n: float = 10.0
    tau_ext: float | None = None
    tau_forward: float | None = None
    duration: float = 8.0
    zetas: tuple[float, ...] = DEFAULT_ZETAS
    methods: tuple[str, ...] = DEFAULT_METHODS
    fl_disturbance: str = "measured"
    #: Actuator limits (docs/limits.md): "ideal" (none: the inner loop is T_inner, section 5.4) or "irb4600" (the
    #: joint is IRB 4600 axis 1 with its rotor and the rated payload's worst inertia, under the saturating
    #: drive; the feedforward is a planned move; the ml controllers are conditioned against windup).
    limits: str | LimitsSpec = "ideal"


@dataclass(frozen=True)
class SisoVisualConfig(_SisoLoopOptions):
    """A section 5.4 case: the SISO camera-on-robot loop.

    Attributes
    ----------
    phi_deg : float
        Initial bearing phi of the reference point (eq. 3.169), |phi| <= alpha/2: eq. 3.178's form, checked with
        this config's ``alpha_deg``. Eq. 3.178 itself prints the bound for the ZED 2's 86.09 deg (|phi| <= 43.045
        deg), which chapter 5's case 2 (phi = 60 deg with alpha = 120 deg) violates (docs/errata.md S13).
    d_deg : float
        Joint disturbance d_qV added to the inner-loop output (eq. 5.28).
    F, alpha_deg : float
        Focal length (mm) and angle of view (deg) (section 5.4: 2.8 mm, 120 deg; section 3.7 and Table A.3:
        86.09 deg, ``alpha_deg=ALPHA_ZED2_DEG``).
    tau_in, omega_n, tau_ext, tau_forward : float
        Inner-loop time constant (0.01 s), outer bandwidth (10 rad/s),
        extra pole of eq. 5.40 (default 1/(10 omega_n)) and eq. 5.23's
        tau_forward (default 0.1 tau_in).
    duration : float
        Simulated time per response (s).
    zetas, methods : tuple
        The family (``run`` can override both).
    fl_disturbance : {"measured", "zero"}
        How the feedback-linearisation interface obtains d (see
        :class:`vsdrake.systems.siso.FeedbackLinearizationInterface`).
    """

    name: str
    phi_deg: float
    d_deg: float

    def __post_init__(self):
        _check_common(self)
        half = self.alpha_deg / 2
        if not abs(self.phi_deg) <= half + 1e-12:
            raise ParameterRangeError(
                f"{self.name}: phi_deg = {self.phi_deg} is out of range; the reference point must start in view, "
                f"|phi| <= alpha/2 = {half:g} deg (the form of eq. 3.178 with alpha_deg = {self.alpha_deg:g}), "
                f"i.e. phi_deg in [{-half:g}, {half:g}]"
            )
        if not abs(self.phi_deg + self.d_deg) < 90:
            raise ParameterRangeError(
                f"{self.name}: phi_deg + d_deg = {self.phi_deg + self.d_deg} puts the point behind the camera; "
                "need |phi + d| < 90 deg"
            )

    @property
    def output_name(self) -> str:
        return "O_z^C (deg)"


@dataclass(frozen=True)
class SisoToolConfig(_SisoLoopOptions):
    """A section 5.5 case: the SISO camera-and-tool loop with feature estimation.

    Attributes
    ----------
    q_V_bar_deg : float
        The static camera joint angle.
    d_deg : float
        Joint disturbance d_qT.
    q_T_target_deg : float
        Target tool angle; v-bar = H(q_T-bar). Must be in view and on the
        monotonic branch |q_T| < acos(L_t/L_VT) of eq. 3.187.
    L_VT, L_t : float
        Distance between the robots and tool length (m).
    switch_time_constant : float
        Offset-decay time constant of the bumpless switch (s).
    Other attributes as :class:`SisoVisualConfig`.
    """

    name: str
    q_V_bar_deg: float
    d_deg: float
    q_T_target_deg: float = 50.0
    L_VT: float = 4.2
    L_t: float = 0.135
    switch_time_constant: float = 0.05

    def __post_init__(self):
        _check_common(self)
        for k in ("L_VT", "L_t", "switch_time_constant"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise ParameterRangeError(f"{self.name}: {k} must be a finite number > 0; got {v!r}")
        if self.L_t >= self.L_VT:
            raise ParameterRangeError(f"{self.name}: need L_t < L_VT; got L_t = {self.L_t}, L_VT = {self.L_VT}")
        if not abs(self.q_V_bar_deg) < 90:
            raise ParameterRangeError(f"{self.name}: q_V_bar_deg must be in (-90, 90); got {self.q_V_bar_deg}")
        branch = math.degrees(math.acos(self.L_t / self.L_VT))
        if not abs(self.q_T_target_deg) < branch:
            raise ParameterRangeError(
                f"{self.name}: q_T_target_deg = {self.q_T_target_deg} is off the monotonic branch of eq. 3.187; "
                f"valid range is (-{branch:.2f}, {branch:.2f}) deg (|q_T| < acos(L_t/L_VT))"
            )
        b = math.degrees(
            float(siso_bearing(math.radians(self.q_T_target_deg), math.radians(self.q_V_bar_deg), self.L_VT, self.L_t))
        )
        if abs(b) > self.alpha_deg / 2:
            raise ParameterRangeError(
                f"{self.name}: the target tool angle {self.q_T_target_deg} deg is out of view (bearing {b:.2f} deg, "
                f"|bearing| must be <= alpha/2 = {self.alpha_deg / 2:g} deg)"
            )

    @property
    def output_name(self) -> str:
        return "q~_T (deg)"

    def view_interval_deg(self, n: int = 36001) -> list[tuple[float, float]]:
        """Intervals of q_T in [-180, 180] deg where I1 is in view (|bearing| <= alpha/2)."""
        q = np.linspace(-np.pi, np.pi, n)
        ok = np.abs(siso_bearing(q, math.radians(self.q_V_bar_deg), self.L_VT, self.L_t)) <= math.radians(
            self.alpha_deg / 2
        )
        out, start = [], None
        for i, v in enumerate(ok):
            if v and start is None:
                start = i
            if (not v or i == n - 1) and start is not None:
                end = i if v else i - 1
                out.append((math.degrees(q[start]), math.degrees(q[end])))
                start = None
        return out


def _check_method(method: str) -> str:
    if method not in METHODS:
        raise InvalidArgumentError(f"unknown SISO method {method!r}; valid methods: {', '.join(METHODS)}")
    return method


def outer_controller_design(config: SisoVisualConfig | SisoToolConfig, method: str, zeta: float):
    """The Youla design of the outer loop for ``method`` (``ml*``: eq. 5.55/5.76; ``fl*``: eq. 5.43/5.72)."""
    _check_method(method)
    if method.startswith("fl"):
        return feedback_linearization_design(zeta, config.omega_n, config.tau_ext)
    if isinstance(config, SisoVisualConfig):
        return model_linearization_visual_design(
            zeta, math.radians(config.phi_deg), F=config.F, tau_in=config.tau_in, omega_n=config.omega_n
        )
    return model_linearization_tool_design(
        zeta,
        math.radians(config.q_V_bar_deg),
        L_VT=config.L_VT,
        L_t=config.L_t,
        F=config.F,
        tau_in=config.tau_in,
        omega_n=config.omega_n,
    )


#: With limits, the SISO joint is IRB 4600 axis 1 (a vertical axis, no gravity, like section 3.7's one-link arms).
SISO_JOINT = 0


@dataclass
class _InnerPorts:
    """The inner loop's ports in ``_build``: q_ref in; [q, q_dot] out; the realisable reference's correction."""

    q_ref: object
    state: object
    correction: object = None
    actuation: object = None
    peak_voltage: object = None


def _add_limited_inner_loop(b, tau: float, limits) -> _InnerPorts:
    """Fig. 5.1's loop on one saturating joint (:class:`SaturatedJoint`), its Gc conditioned against windup."""
    joint = b.AddNamedSystem(
        "inner_joint", SaturatedJoint(limits.joints(SISO_JOINT), IRB4600_MAX_INERTIA_KGM2[SISO_JOINT])
    )
    error = b.AddNamedSystem("inner_error", Adder(2, 1))
    minus_q = b.AddNamedSystem("inner_minus_q", MatrixGain(np.array([[-1.0, 0.0]])))
    gc = add_conditioned_controller(b, "inner_controller", inner_controller(tau, 1))
    b.Connect(joint.GetOutputPort("state"), minus_q.get_input_port())
    b.Connect(minus_q.get_output_port(), error.get_input_port(1))
    b.Connect(error.get_output_port(), gc.error)
    b.Connect(gc.output, joint.GetInputPort("virtual_input"))
    b.Connect(joint.GetOutputPort("virtual_input_correction"), gc.correction)
    correction = b.AddNamedSystem("inner_reference_correction", Gain(1.0 / inner_feedthrough(tau), 1))
    b.Connect(joint.GetOutputPort("virtual_input_correction"), correction.get_input_port())
    return _InnerPorts(
        error.get_input_port(0),
        joint.GetOutputPort("state"),
        correction.get_output_port(),
        joint.GetOutputPort("actuation"),
        joint.GetOutputPort("peak_voltage"),
    )


def _build(config, method, zeta, fl_disturbance, plant_factory, plant_name, inverse, fl_model, v_bar, tool):
    method = _check_method(method)
    plant = plant_factory()
    design = outer_controller_design(config, method, zeta)
    fl = method.startswith("fl")
    ff = method.endswith("_ff")
    b = DiagramBuilder()
    target = b.AddNamedSystem("target", ConstantVectorSource([v_bar]))
    sign = b.AddNamedSystem("feedback_sign", Gain(-1.0, 1))
    error = b.AddNamedSystem("error", Adder(2, 1))
    target_port = target.get_output_port()
    limits = resolve_limits(config.limits)
    conditioned = limits is not None and not fl  # the fl controllers act through the nonlinear interface
    if conditioned:
        outer = add_conditioned_controller(b, "outer_controller", to_linear_system(design.Gc))
        ctrl_in, ctrl_out = outer.error, outer.output
    else:
        ctrl = b.AddNamedSystem("outer_controller", to_linear_system(design.Gc))
        ctrl_in, ctrl_out = ctrl.get_input_port(), ctrl.get_output_port()
    if limits is None:
        inner_system = b.AddNamedSystem("inner_loop", inner_loop_model_system(config.tau_in, with_rate=True))
        inner = _InnerPorts(inner_system.get_input_port(), inner_system.get_output_port())
    else:
        inner = _add_limited_inner_loop(b, config.tau_in, limits)
        b.ExportOutput(inner.actuation, "inner_loop.actuation")
        b.ExportOutput(inner.peak_voltage, "inner_loop.peak_voltage")  # L di/dt included (docs/limits.md)
        if conditioned:
            b.Connect(inner.correction, outer.correction)
    split = b.AddNamedSystem("inner_loop_outputs", Demultiplexer([1, 1]))
    dist = b.AddNamedSystem("disturbance", ConstantVectorSource([math.radians(config.d_deg)]))
    disturbed = b.AddNamedSystem("disturbed_joint", Adder(2, 1))
    plant = b.AddNamedSystem(plant_name, plant)

    b.Connect(sign.get_output_port(), error.get_input_port(1))
    b.Connect(error.get_output_port(), ctrl_in)
    b.Connect(inner.state, split.get_input_port())
    b.Connect(split.get_output_port(0), disturbed.get_input_port(0))
    b.Connect(dist.get_output_port(), disturbed.get_input_port(1))
    b.Connect(disturbed.get_output_port(), plant.GetInputPort("q"))

    # fed-back feature: the measurement (visual) or the bumpless switch (tool)
    if tool:
        est = b.AddNamedSystem(
            "estimator", FeatureEstimator(math.radians(config.q_V_bar_deg), config.L_VT, config.L_t, config.F)
        )
        switch = b.AddNamedSystem("switch", BumplessSwitch(1, config.switch_time_constant))
        b.Connect(split.get_output_port(0), est.GetInputPort("q"))
        b.Connect(plant.GetOutputPort("image_features"), switch.GetInputPort("measured_features"))
        b.Connect(est.GetOutputPort("estimated_features"), switch.GetInputPort("estimated_features"))
        b.Connect(plant.GetOutputPort("view_margin"), switch.GetInputPort("view_margin"))
        feature = switch.GetOutputPort("image_features")
    else:
        feature = plant.GetOutputPort("image_features")
    b.Connect(feature, sign.get_input_port())

    if fl:
        st = b.AddNamedSystem("state_transformation", state_transformation_system(config.tau_in))
        nli = b.AddNamedSystem("nonlinear_interface", FeedbackLinearizationInterface(fl_model, fl_disturbance))
        b.Connect(inner.state, st.get_input_port())
        b.Connect(st.get_output_port(), nli.GetInputPort("w_states"))
        b.Connect(ctrl_out, nli.GetInputPort("virtual_input"))
        b.Connect(feature, nli.GetInputPort("image_features"))
        q_feedback = nli.GetOutputPort("q_feedback")
        b.ExportOutput(nli.GetOutputPort("disturbance_estimate"), "nonlinear_interface.disturbance_estimate")
    else:
        q_feedback = ctrl_out
    if ff and limits is None:
        inv = b.AddNamedSystem("feedforward_inverse", inverse)
        fwd = b.AddNamedSystem("feedforward", to_linear_system(feedforward_filter(config.tau_in, config.tau_forward)))
        ref = b.AddNamedSystem("reference_sum", Adder(2, 1))
        b.Connect(target.get_output_port(), inv.GetInputPort("desired_features"))
        b.Connect(inv.GetOutputPort("q"), fwd.get_input_port())
        b.Connect(q_feedback, ref.get_input_port(0))
        b.Connect(fwd.get_output_port(), ref.get_input_port(1))
        b.Connect(ref.get_output_port(), inner.q_ref)
        b.ExportOutput(fwd.get_output_port(), "feedforward.q_ff")
    elif ff:  # with limits: a planned move (ruckig) from rest at 0 to the inverse of the target, in T_forward's place
        q_ff = _feedforward_target(inverse, v_bar)
        move = plan_feedforward([0.0], [q_ff], limits.joints(SISO_JOINT), planner="ruckig")
        fwd = b.AddNamedSystem("feedforward", PlannedFeedforward(move))
        ref = b.AddNamedSystem("reference_sum", Adder(2, 1))
        b.Connect(q_feedback, ref.get_input_port(0))
        b.Connect(fwd.GetOutputPort("q_ff"), ref.get_input_port(1))
        b.Connect(ref.get_output_port(), inner.q_ref)
        b.ExportOutput(fwd.GetOutputPort("q_ff"), "feedforward.q_ff")
        # the target follows the move (v(q_ff(t)); v(q_ff) = v-bar at its end): the feedback corrects the model's
        # error, not the move the drive cannot make at once
        path = b.AddNamedSystem("path_target", plant_factory())
        b.Connect(fwd.GetOutputPort("q_ff"), path.GetInputPort("q"))
        target_port = path.GetOutputPort("image_features")
    else:
        b.Connect(q_feedback, inner.q_ref)
    b.Connect(target_port, error.get_input_port(0))

    b.ExportOutput(target_port, "target.desired_features")
    for port in ("image_features", "bearing", "view_margin", "features_valid") + (("p_VI",) if tool else ()):
        b.ExportOutput(plant.GetOutputPort(port), f"{plant_name}.{port}")
    b.ExportOutput(split.get_output_port(0), "inner_loop.q")
    b.ExportOutput(split.get_output_port(1), "inner_loop.q_dot")
    b.ExportOutput(disturbed.get_output_port(), "disturbed_joint.q")
    b.ExportOutput(q_feedback, "outer_controller.q_feedback")
    b.ExportOutput(feature, "feedback.image_features")
    if tool:
        b.ExportOutput(switch.GetOutputPort("active_source"), "switch.active_source")
        b.ExportOutput(switch.GetOutputPort("transfer_offset"), "switch.transfer_offset")
        b.ExportOutput(est.GetOutputPort("estimated_features"), "estimator.estimated_features")
    diagram = b.Build()
    diagram.set_name(f"{config.name}[{method}, zeta={zeta:g}]")
    return diagram


def _feedforward_target(inverse, v_bar: float) -> float:
    """The inverse camera model of the target (eq. 5.20 inverted / corrected eq. 5.66), evaluated once."""
    context = inverse.CreateDefaultContext()
    inverse.GetInputPort("desired_features").FixValue(context, [v_bar])
    return float(inverse.GetOutputPort("q").Eval(context)[0])


def build_siso_visual(
    config: SisoVisualConfig, meshcat=None, *, method: str = "ml", zeta: float = 1.0, fl_disturbance: str | None = None
):
    """The SISO camera-movement-adjustment cascade (Figs. 5.4, 5.7, 5.8) as a Diagram.

    Parameters
    ----------
    config : SisoVisualConfig
        phi, d and the loop parameters (section 5.4).
    meshcat : optional
        Accepted for the uniform builder signature; the SISO loops have no
        geometry to draw, so it is not used.
    method : {"ml", "ml_ff", "fl", "fl_ff"}
    zeta : float
        Outer-loop damping ratio (> 0).
    fl_disturbance : {"measured", "zero"}, optional
        How the nonlinear interface gets d (default ``config.fl_disturbance``).
    """
    phi = math.radians(config.phi_deg)
    plant = lambda: SisoCameraOnRobot(phi, config.F, math.radians(config.alpha_deg))  # noqa: E731
    v_bar = float(siso_camera_on_robot(-phi, phi, config.F))  # target O_z = 0: q_V-bar = -phi, v-bar = 0
    return _build(
        config,
        method,
        zeta,
        fl_disturbance or config.fl_disturbance,
        plant,
        "camera",
        SisoCameraOnRobotInverse(phi, config.F),
        VisualFLModel(phi, config.F, config.tau_in),
        v_bar,
        False,
    )


def build_siso_tool(
    config: SisoToolConfig, meshcat=None, *, method: str = "ml", zeta: float = 1.0, fl_disturbance: str | None = None
):
    """The SISO tool-manipulation cascade with feature estimation (Figs. 5.11-5.14) as a Diagram.

    Parameters as :func:`build_siso_visual`; the target image coordinate is
    v-bar = H(q_T-bar) (eq. 3.188 at the target tool angle).
    """
    qV = math.radians(config.q_V_bar_deg)
    plant = lambda: SisoCameraAndTool(qV, config.L_VT, config.L_t, config.F, math.radians(config.alpha_deg))  # noqa: E731
    v_bar = float(siso_camera_and_tool(math.radians(config.q_T_target_deg), qV, config.L_VT, config.L_t, config.F))
    return _build(
        config,
        method,
        zeta,
        fl_disturbance or config.fl_disturbance,
        plant,
        "camera_and_tool",
        SisoCameraAndToolInverse(qV, config.L_VT, config.L_t, config.F),
        ToolFLModel(qV, config.L_VT, config.L_t, config.F, config.tau_in),
        v_bar,
        True,
    )
