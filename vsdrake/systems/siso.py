"""LeafSystems of the chapter-5 SISO loops (Figs. 5.4, 5.7, 5.8, 5.11-5.14).

Thin shells over :mod:`vsdrake.maps.siso` and
:mod:`vsdrake.control.feedback_linearization`: each callback reads its inputs,
calls one pure function and writes the output. Output ports declare their real
prerequisites (inputs only), so a constant input is evaluated once and cached.

Angles are radians; image coordinates are in the unit of ``F`` (mm for the
section 5.4 monocular camera, F = 2.8 mm).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vsdrake.control.feedback_linearization import ToolFLModel, VisualFLModel
from vsdrake.control.youla import ParameterRangeError
from vsdrake.errors import InvalidArgumentError
from vsdrake.maps.siso import siso_camera_and_tool_inverse, siso_camera_on_robot_inverse
from vsdrake.systems.switch import BumplessSwitch  # noqa: F401  (re-export)

__all__ = [
    "SisoCameraOnRobot",
    "SisoCameraAndTool",
    "SisoCameraOnRobotInverse",
    "SisoCameraAndToolInverse",
    "FeatureEstimator",
    "FeedbackLinearizationInterface",
    "BumplessSwitch",
]


def _check_alpha(alpha):
    if not (0 < alpha < math.pi):
        raise ParameterRangeError(f"angle of view alpha must be in (0 deg, 180 deg); got {math.degrees(alpha):.4g} deg")
    return float(alpha)


def _check_pos(name, v):
    if not (np.isfinite(v) and v > 0):
        raise ParameterRangeError(f"{name} must be a finite number > 0; got {v!r}")
    return float(v)


class _SisoCamera(LeafSystem):
    """Common ports of the SISO camera plants (input: the disturbed joint angle q~)."""

    def __init__(self, alpha: float, extra_outputs=()):
        super().__init__()
        self._alpha = _check_alpha(alpha)
        self._q_port = self.DeclareVectorInputPort(name="q", size=1)
        deps = {self.input_port_ticket(self._q_port.get_index())}
        self.DeclareVectorOutputPort(
            "image_features", BasicVector(1), self._calc_image_features, prerequisites_of_calc=deps
        )
        self.DeclareVectorOutputPort("bearing", BasicVector(1), self._calc_bearing, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("view_margin", BasicVector(1), self._calc_view_margin, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "features_valid", BasicVector(1), self._calc_features_valid, prerequisites_of_calc=deps
        )
        for name, size, calc in extra_outputs:
            self.DeclareVectorOutputPort(name, BasicVector(size), calc, prerequisites_of_calc=deps)

    def _bearing(self, q):  # pragma: no cover - overridden
        raise NotImplementedError

    def _feature(self, q):  # pragma: no cover - overridden
        raise NotImplementedError

    def _q(self, context) -> float:
        return float(self._q_port.Eval(context)[0])

    def _calc_image_features(self, context, output):
        output.SetAtIndex(0, self._feature(self._q(context)))

    def _calc_bearing(self, context, output):
        output.SetAtIndex(0, self._bearing(self._q(context)))

    def _calc_view_margin(self, context, output):
        # eq. 3.176: the point is seen while |bearing| <= alpha/2
        output.SetAtIndex(0, self._alpha / 2 - abs(self._bearing(self._q(context))))

    def _calc_features_valid(self, context, output):
        output.SetAtIndex(0, 1.0 if abs(self._bearing(self._q(context))) <= self._alpha / 2 else 0.0)


class SisoCameraOnRobot(_SisoCamera):
    """One-DoF camera-on-robot plant, eq. 3.170: v = F tan(phi + q~_V).

    .. pydrake_system::

        name: SisoCameraOnRobot
        input_ports:
        - q
        output_ports:
        - image_features
        - bearing
        - view_margin
        - features_valid

    ``q`` is the disturbed camera joint q~_V = q_V + d. ``bearing`` = phi + q~_V
    is the reference point's angle off the optical axis (the camera orientation
    O_z^C of section 5.4); ``view_margin`` = alpha/2 - |bearing| (>= 0 in view,
    eq. 3.176) and ``features_valid`` its 0/1 indicator. ``image_features`` is
    the analytic v even outside the view (a real camera would have none).
    """

    def __init__(self, phi: float, F: float = 2.8, alpha: float = math.radians(120)):
        self.phi = float(phi)
        self.F = _check_pos("F", F)
        if not abs(self.phi) < math.pi / 2:
            raise ParameterRangeError(f"phi must be in (-90 deg, 90 deg); got {math.degrees(self.phi):.4g} deg")
        super().__init__(alpha)

    def _bearing(self, q):
        return self.phi + q

    def _feature(self, q):
        # eq. 3.170 (== siso_camera_on_robot; scalar math path, tested equal)
        return self.F * math.tan(self.phi + q)


class SisoCameraAndTool(_SisoCamera):
    """One-DoF camera-and-tool plant, eq. 3.187: v = F (Q(q~_T) + tan q_V)/(1 - Q tan q_V).

    .. pydrake_system::

        name: SisoCameraAndTool
        input_ports:
        - q
        output_ports:
        - image_features
        - bearing
        - view_margin
        - features_valid
        - p_VI

    ``q`` is the disturbed tool joint q~_T; the camera is static at q_V-bar.
    ``p_VI`` = [X, Y] of the tool point I1 in the camera robot's base frame V,
    X = L_VT - L_t cos q~_T and Y = -L_t sin q~_T (so that eq. 3.184's camera
    coordinates are Z_c = X cos q_V + Y sin q_V, Y_c = X sin q_V - Y cos q_V).
    X is the output of Figs. 5.20-5.21.
    """

    def __init__(
        self, q_V_bar: float, L_VT: float = 4.2, L_t: float = 0.135, F: float = 2.8, alpha: float = math.radians(120)
    ):
        self.q_V_bar = float(q_V_bar)
        self.L_VT = _check_pos("L_VT", L_VT)
        self.L_t = _check_pos("L_t", L_t)
        self.F = _check_pos("F", F)
        if self.L_t >= self.L_VT:
            raise ParameterRangeError(f"need L_t < L_VT; got L_t = {L_t}, L_VT = {L_VT}")
        super().__init__(alpha, extra_outputs=[("p_VI", 2, self._calc_p_VI)])

    def _bearing(self, q):
        # atan Q(q) + q_V (== siso_bearing; scalar math path, tested equal)
        return math.atan2(self.L_t * math.sin(q), self.L_VT - self.L_t * math.cos(q)) + self.q_V_bar

    def _feature(self, q):
        # eq. 3.187 as F tan(atan Q + q_V) (== siso_camera_and_tool)
        return self.F * math.tan(self._bearing(q))

    def _calc_p_VI(self, context, output):
        q = float(self._q_port.Eval(context)[0])
        output.SetFromVector([self.L_VT - self.L_t * math.cos(q), -self.L_t * math.sin(q)])


class SisoCameraOnRobotInverse(LeafSystem):
    """Target joint angle from the target image coordinate: q_V = atan(v/F) - phi (inverse of eq. 3.171).

    .. pydrake_system::

        name: SisoCameraOnRobotInverse
        input_ports:
        - desired_features
        output_ports:
        - q
    """

    def __init__(self, phi: float, F: float = 2.8):
        super().__init__()
        self.phi, self.F = float(phi), _check_pos("F", F)
        self._memo = None
        self._v_port = self.DeclareVectorInputPort(name="desired_features", size=1)
        self.DeclareVectorOutputPort(
            "q", BasicVector(1), self._calc_q, prerequisites_of_calc={self.input_port_ticket(self._v_port.get_index())}
        )

    def _calc_q(self, context, output):
        v = float(self._v_port.Eval(context)[0])
        if self._memo is None or self._memo[0] != v:  # the target is constant; Drake re-evaluates it per step
            self._memo = (v, float(siso_camera_on_robot_inverse(v, self.phi, self.F)))
        output.SetAtIndex(0, self._memo[1])


class SisoCameraAndToolInverse(LeafSystem):
    """Feedforward inverse of the camera-and-tool model (Fig. 5.12), corrected eq. 5.66.

    q_T = asin((L_VT/L_t) sin sigma) - sigma, sigma = atan(v/F) - q_V (docs/errata.md S1).

    .. pydrake_system::

        name: SisoCameraAndToolInverse
        input_ports:
        - desired_features
        output_ports:
        - q
    """

    def __init__(self, q_V_bar: float, L_VT: float = 4.2, L_t: float = 0.135, F: float = 2.8):
        super().__init__()
        self.q_V_bar, self.L_VT, self.L_t, self.F = float(q_V_bar), float(L_VT), float(L_t), float(F)
        self._memo = None
        self._v_port = self.DeclareVectorInputPort(name="desired_features", size=1)
        self.DeclareVectorOutputPort(
            "q", BasicVector(1), self._calc_q, prerequisites_of_calc={self.input_port_ticket(self._v_port.get_index())}
        )

    def _calc_q(self, context, output):
        v = float(self._v_port.Eval(context)[0])
        if self._memo is None or self._memo[0] != v:  # pure function of v: memoise the last value
            self._memo = (v, float(siso_camera_and_tool_inverse(v, self.q_V_bar, self.L_VT, self.L_t, self.F)))
        output.SetAtIndex(0, self._memo[1])


class FeatureEstimator(LeafSystem):
    """2D feature estimate of section 5.3.4: p~_I1 = F (Q(q_T) + tan q_V)/(1 - Q(q_T) tan q_V).

    .. pydrake_system::

        name: FeatureEstimator
        input_ports:
        - q
        output_ports:
        - estimated_features

    ``q`` is the tool joint angle the control system knows (the inner-loop
    output q_T, without the unknown disturbance d). The estimate uses the
    camera's target angle q_V-bar (the printed eq. 5.57 writes q~_V).
    """

    def __init__(self, q_V_bar: float, L_VT: float = 4.2, L_t: float = 0.135, F: float = 2.8):
        super().__init__()
        self.q_V_bar, self.L_VT, self.L_t, self.F = float(q_V_bar), float(L_VT), float(L_t), float(F)
        self._q_port = self.DeclareVectorInputPort(name="q", size=1)
        self.DeclareVectorOutputPort(
            "estimated_features",
            BasicVector(1),
            self._calc_estimated_features,
            prerequisites_of_calc={self.input_port_ticket(self._q_port.get_index())},
        )

    def _calc_estimated_features(self, context, output):
        q = float(self._q_port.Eval(context)[0])
        # eq. 5.57 == siso_camera_and_tool (scalar math path, tested equal)
        b = math.atan2(self.L_t * math.sin(q), self.L_VT - self.L_t * math.cos(q)) + self.q_V_bar
        output.SetAtIndex(0, self.F * math.tan(b))


class FeedbackLinearizationInterface(LeafSystem):
    """The nonlinear interface of Figs. 5.7/5.13: q_feedback = (U - R)/G (eq. 5.47).

    .. pydrake_system::

        name: FeedbackLinearizationInterface
        input_ports:
        - virtual_input
        - w_states
        - image_features
        output_ports:
        - q_feedback
        - disturbance_estimate

    ``virtual_input`` is U from the outer Youla controller (eq. 5.43/5.72);
    ``w_states`` = [W, W', W''] from the state transformation (eqs. 5.44-5.46);
    ``image_features`` is the fed-back feature y. R and G (eqs. 5.30-5.31,
    5.67-5.71 corrected) contain the joint disturbance d. With
    ``disturbance_estimate="measured"`` d is recovered from y as h^-1(y) - q
    (exact for a measured y, i.e. the text's R and G realised without knowing
    d); with ``"zero"`` the interface uses d = 0.
    """

    def __init__(self, model: VisualFLModel | ToolFLModel, disturbance_estimate: str = "measured"):
        super().__init__()
        if disturbance_estimate not in ("measured", "zero"):
            raise InvalidArgumentError(
                f"disturbance_estimate must be 'measured' or 'zero'; got {disturbance_estimate!r}"
            )
        self._model = model
        self._measured = disturbance_estimate == "measured"
        self._U_port = self.DeclareVectorInputPort(name="virtual_input", size=1)
        self._w_port = self.DeclareVectorInputPort(name="w_states", size=3)
        self._y_port = self.DeclareVectorInputPort(name="image_features", size=1)
        deps = {self.input_port_ticket(p.get_index()) for p in (self._U_port, self._w_port, self._y_port)}
        self.DeclareVectorOutputPort("q_feedback", BasicVector(1), self._calc_q_feedback, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "disturbance_estimate", BasicVector(1), self._calc_disturbance_estimate, prerequisites_of_calc=deps
        )

    def _d_hat(self, context, W, Wd):
        if not self._measured:
            return 0.0
        return float(self._model.disturbance_from_feature(float(self._y_port.Eval(context)[0]), W, Wd))

    def _calc_q_feedback(self, context, output):
        W, Wd, Wdd = (float(x) for x in self._w_port.Eval(context))
        U = float(self._U_port.Eval(context)[0])
        R, G = self._model.R_G(W, Wd, Wdd, self._d_hat(context, W, Wd))
        # eq. 5.47 is defined only for G != 0 (G = 0 where d sigma/d theta = 0 for the tool)
        output.SetAtIndex(0, (U - R) / G if G != 0 else np.nan)

    def _calc_disturbance_estimate(self, context, output):
        W, Wd, _ = (float(x) for x in self._w_port.Eval(context))
        output.SetAtIndex(0, self._d_hat(context, W, Wd))
