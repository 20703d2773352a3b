"""The adaptive MIMO outer-loop controller of Figs. 6.3 / 6.7 as a discrete LeafSystem."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

import vsdrake.jit as jit
from vsdrake.control.adaptive import FEATURE_GUARD, AdaptiveYoulaLaw, check_dls_measure, features_lost
from vsdrake.control.kernels import controller_update_kernel
from vsdrake.errors import InvalidArgumentError, InvalidTypeError
from vsdrake.kinematics import singularity_measure
from vsdrake.maps.mimo import ToolModel, VisualModel, h_jacobian, hbar, phi, psi_jacobian

__all__ = ["AdaptiveYoulaController"]

_NO_CORRECTION = np.zeros(6)
_NO_CORRECTION.flags.writeable = False


class AdaptiveYoulaController(LeafSystem):
    """q_feedback = C_d(z) [J_DLS^+(q~) (desired_features - image_features)] (chapter 6).

    At every periodic update (``period`` s): estimate q~ from the features (eq. 6.20
    ``hbar`` for a :class:`ToolModel`, eq. 6.28 ``phi`` for a :class:`VisualModel`)
    or read the encoders (``estimate="encoders"``), linearise (J_H 6x6 / J_Psi 9x6),
    SVD + smooth DLS (eqs. 6.30-6.35), and advance the fixed filter C(s)
    (see :mod:`vsdrake.control.adaptive`). Eq. (6.34)'s lambda follows the arm's
    :func:`~vsdrake.kinematics.singularity_measure` at q~ (``dls_measure="kinematic"``,
    section 6.3: damping near a singular configuration) or, with
    ``dls_measure="features"``, J's own sigma_min / sigma_1 (errata X4). With the two on-axis tool markers J_H has
    rank 5: joint 6 gets no feedback (its estimate is kept from ``q_initial``).

    If any ``features_valid`` entry is < 0.5 or a feature is NaN, the filter gets zero
    input (it holds its integral; the estimate, sigma_min and damping keep their last
    values) and ``features_lost`` reports it.

    .. pydrake_system::

        name: AdaptiveYoulaController
        input_ports:
        - image_features
        - desired_features
        - features_valid
        - q
        - reference_correction (limited only)
        output_ports:
        - q_feedback
        - q_estimate
        - sigma_min
        - damping
        - features_lost
        - singularity_measure

    ``sigma_min`` is J's sigma_min / sigma_1, ``singularity_measure`` the value eq. (6.34) was
    evaluated at. ``q`` (6) is read only with ``estimate="encoders"``. ``feedback_points`` (marker
    indices) restricts the feedback to those markers' errors: ``(0, 1)`` for the visual
    system is the reading of eq. (6.33)'s zero block in output coordinates that reproduces
    section 7.2.1 (R3 not fed back; docs/errata.md X12).

    ``limited=True`` (``limits: irb4600``, docs/limits.md): ``q_feedback`` ramps from the last update's value to
    this one's over the period instead of stepping, and the input ``reference_correction`` (the realisable minus
    the commanded reference, (v_applied - v) / D_in from the saturating inner loops) conditions the filter
    against windup: x+ = A x + B (u + D^-1 correction) (:mod:`vsdrake.control.antiwindup`).
    """

    def __init__(
        self,
        model,
        q_initial,
        *,
        period: float = 0.002,
        zeta: float = 1.5,
        omega_n: float = 10.0,
        tau_in: float = 0.01,
        estimate: str = "features",
        refine: bool = False,
        feedback_points=None,
        dls_measure: str = "kinematic",
        limited: bool = False,
        **dls,
    ):
        super().__init__()
        check_dls_measure(dls_measure)
        if isinstance(model, ToolModel):
            self._rank = model.observable_rank
            self._estimate_fn = lambda f, q_prev: hbar(f, model, q_prev, refine=refine)
            jacobian = lambda q: h_jacobian(q, model)  # noqa: E731
        elif isinstance(model, VisualModel):
            self._rank = 6
            self._estimate_fn = lambda f, q_prev: phi(f, model, q_prev, refine=refine)
            jacobian = lambda q: psi_jacobian(q, model)  # noqa: E731
        else:
            raise InvalidTypeError(f"model must be a ToolModel or a VisualModel; got {type(model).__name__}")
        self._weights = np.ones(3 * model.n_points)  # the rows of J fed back (1) or not (0)
        params = model.params
        self._measure_fn = (
            (lambda q: float(singularity_measure(q, params))) if dls_measure == "kinematic" else (lambda q: None)
        )
        self._jacobian_fn = jacobian
        #: indices of the markers whose errors are fed back (default: all)
        points = tuple(range(model.n_points)) if feedback_points is None else tuple(feedback_points)
        if (
            not points
            or len(set(points)) != len(points)
            or not all(
                isinstance(i, (int, np.integer)) and not isinstance(i, bool) and 0 <= i < model.n_points for i in points
            )
        ):
            raise InvalidArgumentError(
                f"feedback_points must be distinct integer marker indices in 0..{model.n_points - 1}; "
                f"got {feedback_points!r}"
            )
        self.feedback_points = tuple(int(i) for i in points)
        if len(self.feedback_points) < model.n_points:
            # Only these markers' rows of J (the others weighted 0): their errors get no gain. Two of the
            # three reference points leave the rotation about their line unseen, so the rank drops to 5.
            w = np.zeros(3 * model.n_points)
            for i in self.feedback_points:
                w[3 * i : 3 * i + 3] = 1.0
            self._weights = w
            self._jacobian_fn = lambda q: w[:, None] * jacobian(q)
            self._rank = min(
                self._rank,
                3 * len(self.feedback_points) - 1 if len(self.feedback_points) == 2 else 3 * len(self.feedback_points),
            )
        if estimate not in ("features", "encoders"):
            raise InvalidArgumentError(f"estimate must be 'features' or 'encoders'; got {estimate!r}")
        self._estimate = estimate
        q_initial = np.asarray(q_initial, float)
        if q_initial.shape != (6,) or not np.all(np.isfinite(q_initial)):
            raise InvalidArgumentError(f"q_initial must be 6 finite joint angles; got {q_initial!r}")
        self.law = AdaptiveYoulaLaw(zeta=zeta, omega_n=omega_n, tau_in=tau_in, period=period, **dls)
        self.period = float(period)
        n_f = 3 * model.n_points
        self._features_port = self.DeclareVectorInputPort(name="image_features", size=n_f)
        self._desired_port = self.DeclareVectorInputPort(name="desired_features", size=n_f)
        self._valid_port = self.DeclareVectorInputPort(name="features_valid", size=model.n_points)
        self._q_port = self.DeclareVectorInputPort(name="q", size=6)
        #: limits: q_feedback ramps over each period, and the inner loops' saturation share (the realisable minus the
        #: commanded reference) conditions the filter against windup
        self._limited = bool(limited)
        self._correction_port = (
            self.DeclareVectorInputPort(name="reference_correction", size=6) if self._limited else None
        )
        nx = self.law.n_states
        # One discrete state group per output, so every output is a (C++) state output port:
        # loggers and the downstream Adder read them without calling into Python.
        self._groups = {}
        for name, init in (
            ("filter", np.zeros(nx)),
            ("q_feedback", np.zeros(6)),
            ("q_estimate", q_initial),
            ("sigma_min", np.zeros(1)),
            ("damping", np.zeros(1)),
            ("features_lost", np.zeros(1)),
            ("singularity_measure", np.zeros(1)),
            ("feedback_segment", np.zeros(13)),  # limits: [start, rate, update time] of q_feedback's ramp
        ):
            self._groups[name] = self.DeclareDiscreteState(np.array(init, float))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_controller)
        self.DeclareForcedDiscreteUpdateEvent(self._update_controller)  # for tests and single steps
        for name in ("q_feedback", "q_estimate", "sigma_min", "damping", "features_lost", "singularity_measure"):
            if name == "q_feedback" and self._limited:
                # limits: q_feedback ramps to each update's value over the period (no staircase for the inner
                # loop's high-frequency gain D = 3 / tau_in^2)
                self.DeclareVectorOutputPort(
                    name,
                    6,
                    self._calc_ramped_feedback,
                    prerequisites_of_calc={self.xd_ticket(), self.time_ticket()},
                )
                continue
            self.DeclareStateOutputPort(name, self._groups[name])
        #: number of failed estimates (estimate kept from the previous update)
        self.estimation_failures = 0
        #: the constants of the one-call compiled update (controller_update_kernel), where it applies: three
        #: markers, the physical projection, no refinement, the features' estimate, valid DLS options
        self._fused = None
        tool = isinstance(model, ToolModel)
        if (
            model.n_points == 3
            and (model.observable_rank == 6 if tool else not model.literal_projection)
            and not refine
            and estimate == "features"
            and self.law._kernel_options is not None
        ):
            geo, dh, limits, X_a, X_b, points, cam = model.kernel_arrays
            # the tool's arrays are (..., X_CT, X_TC, ...), the visual's (..., X_EC, X_CE, ...): the estimate
            # reads X_TC / X_CE, the Jacobian X_CT / X_EC
            lam_max, delta, sigma_th, scale = self.law._kernel_options
            self._fused = (
                (not tool, X_b, X_a, points, cam, geo, dh, limits, self._weights, int(self._rank)),
                (dls_measure == "kinematic", float(params.L2 + params.L4), lam_max, delta, sigma_th, scale),
                (FEATURE_GUARD, self.law.A, self.law.B, self.law.C, self.law.D),
            )

    def _update_controller(self, context, discrete_state):
        g = self._groups
        f = self._features_port.Eval(context)
        valid = self._valid_port.Eval(context)
        q_prev = context.get_discrete_state(g["q_estimate"]).get_value()
        if self._fused is not None and jit.ENABLED and self._update_fused(context, discrete_state, f, valid, q_prev):
            return
        lost = features_lost(f, valid)
        if self._estimate == "encoders":
            q_est = np.array(self._q_port.Eval(context), float)
        elif lost:
            q_est = q_prev
        else:
            try:
                q_est = self._estimate_fn(f, q_prev)
            except ValueError:  # FeatureError, InvalidDisparityError, UnreachablePoseError
                self.estimation_failures += 1
                q_est = q_prev
        x = context.get_discrete_state(g["filter"]).get_value()
        if lost:  # no measurement: zero input to the filter (it holds its integral); J is not needed
            J_pinv = error = None
        else:
            error = self._desired_port.Eval(context) - f
            J_pinv, sigma_min, measure, lam = self.law.gain_terms(
                self._jacobian_fn(q_est), self._rank, self._measure_fn(q_est)
            )
        correction = self._correction_port.Eval(context) if self._limited else None
        y, x_next = self.law.advance(x, J_pinv, error, correction)
        terms = None if lost else (sigma_min, lam, measure)
        self._write(context, discrete_state, y, x_next, q_est, lost, terms)

    def _update_fused(self, context, discrete_state, f, valid, q_prev) -> bool:
        """The update in one compiled call (control.kernels.controller_update_kernel: the same kernels in the same
        order as the step-by-step path below, so the same numbers); False where that kernel declines."""
        g = self._groups
        maps, dls, law = self._fused
        x = context.get_discrete_state(g["filter"]).get_value()
        has = self._limited
        correction = np.asarray(self._correction_port.Eval(context), float) if has else _NO_CORRECTION
        if not (f.dtype == valid.dtype == q_prev.dtype == x.dtype == np.float64 and f.shape == (maps[3].size,)):
            return False
        visual, *arrays = maps
        q_est, y, x_next, lost, sigma_min, measure, lam, status = controller_update_kernel(
            visual, f, valid, self._desired_port.Eval(context), q_prev, x, *arrays, *dls, *law, correction, has
        )
        if status != 0:
            return False
        self._write(context, discrete_state, y, x_next, q_est, lost, None if lost else (sigma_min, lam, measure))
        return True

    def _write(self, context, discrete_state, y, x_next, q_est, lost, terms) -> None:
        """The update's new state; ``terms`` (sigma_min, lambda, measure), None when the features were lost (the
        last values are kept)."""
        g = self._groups
        if self._limited:  # the ramp to y over this period, and the conditioning (control/antiwindup.py)
            y_prev = context.get_discrete_state(g["q_feedback"]).get_value()
            discrete_state.set_value(
                g["feedback_segment"], np.r_[y_prev, (y - y_prev) / self.period, context.get_time()]
            )
        if terms is not None:
            sigma_min, lam, measure = terms
            discrete_state.set_value(g["sigma_min"], [sigma_min])
            discrete_state.set_value(g["damping"], [lam])
            discrete_state.set_value(g["singularity_measure"], [measure])
        discrete_state.set_value(g["filter"], x_next)
        discrete_state.set_value(g["q_feedback"], y)
        discrete_state.set_value(g["q_estimate"], q_est)
        discrete_state.set_value(g["features_lost"], [float(lost)])

    def _calc_ramped_feedback(self, context, output):
        seg = context.get_discrete_state(self._groups["feedback_segment"]).get_value()
        elapsed = min(max(context.get_time() - seg[12], 0.0), self.period)
        output.SetFromVector(seg[:6] + seg[6:12] * elapsed)
