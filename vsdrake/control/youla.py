"""Youla (Q-) parameterisation of SISO controllers (chapter 5) with python-control.

Given a plant G(s) and a desired closed loop T(s), the Youla design of
section 5.1 (eqs. 5.9-5.17) is

    Y  = T / G             (eq. 5.12, the Youla parameter)
    S  = 1 - T             (eq. 5.13)
    Gc = Y / S = T / (G S) (eq. 5.17)

The loop is internally stable iff T is stable and proper and the interpolation
conditions hold (eqs. 5.10-5.11): at every unstable pole p of G (Re p >= 0,
including the origin) of multiplicity m, S has a zero of multiplicity m, i.e.
T(p) = 1 and T^(k)(p) = 0 for k = 1..m-1; and at every unstable zero z of G,
T has a zero of the same multiplicity (so Y stays stable).

:func:`youla_design` checks these conditions, forms Y, S and Gc with the
structural cancellations done by exact polynomial deflation, removes any other
common pole-zero pairs (root matching as in ``control.minreal``, accepted only
when the reduced transfer function reproduces the unreduced one to 1e-9
relative on a frequency grid), and returns a :class:`YoulaDesign`.

The designs of chapter 5 are provided as functions:

========================================  =====================================
:func:`inner_loop_design`                 eqs. 5.9-5.17 (corrected Gc)
:func:`inner_loop_printed_controller`     eq. 5.17 as printed (unstable)
:func:`feedforward_filter`                eqs. 5.22-5.23
:func:`feedback_linearization_design`     eqs. 5.37-5.43 (and 5.72)
:func:`model_linearization_design`        eqs. 5.51-5.55 (and 5.76)
:func:`model_linearization_visual_design` eq. 5.55 with C1 = F / cos^2(phi)
:func:`model_linearization_tool_design`   eq. 5.76 with K1 of eq. 5.74
========================================  =====================================

:func:`tf_realization` gives a transfer function's minimal realisation (block-diagonal over n
channels); :func:`vsdrake.systems.linear.to_linear_system` makes it a Drake ``LinearSystem``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from vsdrake.errors import InvalidArgumentError, VsdrakeError

__all__ = [
    "YoulaError",
    "ParameterRangeError",
    "YoulaDesign",
    "youla_design",
    "realize",
    "tf_realization",
    "inner_loop_model_realization",
    "inner_loop_T",
    "inner_loop_design",
    "inner_loop_printed_controller",
    "feedforward_filter",
    "feedback_linearization_T",
    "feedback_linearization_design",
    "second_order_T",
    "model_linearization_design",
    "model_linearization_visual_design",
    "model_linearization_tool_design",
    "camera_gain_C1",
    "tool_gain_K1",
    "DEFAULT_TAU_IN",
    "DEFAULT_OMEGA_N",
]

#: Inner-loop time constant of sections 5.1 and 5.4 (bandwidth 100 rad/s).
DEFAULT_TAU_IN = 0.01
#: Outer-loop natural frequency of sections 5.2-5.5 (bandwidth 10 rad/s).
DEFAULT_OMEGA_N = 10.0

# Relative tolerance of the interpolation checks (Taylor coefficients of S and T).
_INTERP_RTOL = 1e-8
# Relative accuracy every cancellation must keep on the verification grid.
_VERIFY_RTOL = 1e-9
# A pole with Re(p) >= -_UNSTABLE_ATOL * max(1, |p|) counts as unstable (origin included).
_UNSTABLE_ATOL = 1e-9


class YoulaError(VsdrakeError, ValueError):
    """A Youla design is impossible: interpolation conditions, properness, stability."""


class ParameterRangeError(VsdrakeError, ValueError):
    """A design parameter (tau, zeta, omega_n, phi, ...) is outside its valid range."""


# ----------------------------------------------------------------------------- polynomials


def _trim(p: np.ndarray, rtol: float = 1e-14) -> np.ndarray:
    """Drop leading coefficients that are zero relative to the largest one."""
    p = np.atleast_1d(np.asarray(p, float))
    scale = np.max(np.abs(p)) if p.size else 0.0
    if scale == 0.0:
        return np.array([0.0])
    nz = np.nonzero(np.abs(p) > rtol * scale)[0]
    return p[nz[0] :] if nz.size else np.array([0.0])


def _deg(p: np.ndarray) -> int:
    return len(_trim(p)) - 1


def _num_den(tf) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(tf, control.TransferFunction):
        raise YoulaError(f"expected a control.TransferFunction, got {type(tf).__name__}")
    if tf.ninputs != 1 or tf.noutputs != 1:
        raise YoulaError(f"youla_design is SISO; got a {tf.noutputs}x{tf.ninputs} transfer function")
    if tf.dt not in (0, None):
        raise YoulaError(f"youla_design works in continuous time; got a discrete system with dt = {tf.dt}")
    return _trim(tf.num[0][0]), _trim(tf.den[0][0])


def _tf(num, den) -> control.TransferFunction:
    num, den = _trim(num), _trim(den)
    # Normalise to a monic denominator (readable coefficients, stable comparisons).
    lead = den[0]
    return control.TransferFunction(num / lead, den / lead)


def _taylor(p: np.ndarray, s0: complex, m: int) -> np.ndarray:
    """First m Taylor coefficients of polynomial p about s0: p(s0 + h) = sum c_k h^k."""
    out = np.zeros(m, complex)
    q = np.asarray(p, complex)
    fact = 1.0
    for k in range(m):
        out[k] = np.polyval(q, s0) / fact
        q = np.polyder(q) if q.size > 1 else np.array([0.0])
        fact *= k + 1
    return out


def _coef_scale(p: np.ndarray, s0: complex, m: int) -> np.ndarray:
    """Scale of each Taylor coefficient (same sum with |coefficients| and |s0|)."""
    return np.abs(_taylor(np.abs(p), abs(s0), m)).real


def _root_groups(p: np.ndarray, select=lambda x: True, tol: float = 1e-4) -> list[tuple[complex, int]]:
    """Distinct roots of p passing ``select`` with their multiplicities.

    Multiple roots come out of ``np.roots`` spread by ~eps^(1/m) (relative);
    roots within ``tol`` (relative) are one cluster, represented by its mean
    (accurate to ~eps, unlike its members).
    """
    if _deg(p) < 1:
        return []
    r = np.roots(_trim(p))
    r = r[[bool(select(x)) for x in r]]
    groups: list[list[complex]] = []
    for x in sorted(r, key=lambda z: (z.real, z.imag)):
        for g in groups:
            if abs(x - np.mean(g)) <= tol * max(1.0, abs(x)):
                g.append(x)
                break
        else:
            groups.append([x])
    out = []
    for g in groups:
        c = complex(np.mean(g))
        if abs(c.imag) <= 1e-9 * max(1.0, abs(c)):
            c = complex(c.real, 0.0)
        if abs(c) <= 1e-12:
            c = 0j
        out.append((c, len(g)))
    return out


def _real_factor(roots_mult: list[tuple[complex, int]]) -> np.ndarray:
    """Real polynomial prod (s - r)^m over roots (conjugates implied for Im r > 0, skipped for Im r < 0)."""
    f = np.array([1.0])
    for r, m in roots_mult:
        if r.imag < 0:
            continue
        base = np.array([1.0, -r.real]) if r.imag == 0 else np.array([1.0, -2 * r.real, abs(r) ** 2])
        for _ in range(m):
            f = np.polymul(f, base)
    return f


def _deflate(p: np.ndarray, factor: np.ndarray, what: str) -> np.ndarray:
    """Exact division p / factor; the remainder must vanish (relative to p)."""
    if len(factor) == 1:
        return p / factor[0]
    q, r = np.polydiv(p, factor)
    scale = np.max(np.abs(p))
    if r.size and np.max(np.abs(r)) > 1e-7 * scale:
        raise YoulaError(
            f"internal cancellation failed for {what}: remainder {np.max(np.abs(r)):.3g} (scale {scale:.3g})"
        )
    return _trim(q)


def _is_unstable(x: complex) -> bool:
    return x.real >= -_UNSTABLE_ATOL * max(1.0, abs(x))


# ------------------------------------------------------------------ frequency-grid checks


def _grid(*polys) -> np.ndarray:
    mags = [abs(r) for p in polys if _deg(p) >= 1 for r in np.roots(_trim(p)) if abs(r) > 1e-12]
    lo = min(mags) if mags else 1.0
    hi = max(mags) if mags else 1.0
    return 1j * np.logspace(np.log10(lo) - 2, np.log10(hi) + 2, 200)


def _eval(num, den, s) -> np.ndarray:
    return np.polyval(num, s) / np.polyval(den, s)


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-300)))


def _cancel_common(num: np.ndarray, den: np.ndarray, s_grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove common roots of num and den (cluster matching, exact deflation, verified).

    Roots are clustered (multiple roots by their mean), clusters of num and den
    whose means agree are cancelled with the smaller multiplicity by exact
    polynomial division. Tolerances go from loose to tight; a cancellation is
    accepted only if the reduced ratio equals the original to ``_VERIFY_RTOL``
    on ``s_grid``.
    """
    if _deg(num) < 1 or _deg(den) < 1:
        return num, den
    ref = _eval(num, den, s_grid)
    for tol in (1e-4, 1e-6, 1e-8):
        zc = _root_groups(num, tol=tol)
        pc = _root_groups(den, tol=tol)
        common = []
        for z, mz in zc:
            if z.imag < 0:
                continue  # the conjugate carries it
            for i, (p, mp) in enumerate(pc):
                if mp and abs(z - p) <= 10 * tol * max(1.0, abs(z)):
                    r = 0.5 * (z + p)
                    r = complex(r.real, 0.0) if z.imag == 0 and p.imag == 0 else r
                    common.append((r, min(mz, mp)))
                    pc[i] = (p, 0)
                    break
        if not common:
            return num, den
        f = _real_factor(common)
        try:
            n2 = _deflate(num, f, "numerator")
            d2 = _deflate(den, f, "denominator")
        except YoulaError:
            continue
        if _rel_err(_eval(n2, d2, s_grid), ref) <= _VERIFY_RTOL:
            return n2, d2
    return num, den


# --------------------------------------------------------------------------------- design


@dataclass(frozen=True)
class YoulaDesign:
    """A Youla design: plant, closed loop and the derived transfer functions (all minimal).

    Attributes
    ----------
    G : control.TransferFunction
        Plant (for the outer loops: the nominal/linearised plant).
    T : control.TransferFunction
        Complementary sensitivity, the designed closed loop from reference to output.
    Y : control.TransferFunction
        Youla parameter Y = T / G (eq. 5.12), the closed loop from reference to plant input.
    S : control.TransferFunction
        Sensitivity S = 1 - T (eq. 5.13).
    Gc : control.TransferFunction
        Feedback controller Gc = Y / S (eq. 5.17), acting on e = r - y.
    name : str
        What the design is (for plots and logs).
    """

    G: control.TransferFunction
    T: control.TransferFunction
    Y: control.TransferFunction
    S: control.TransferFunction
    Gc: control.TransferFunction
    name: str = ""

    def closed_loop(self) -> control.TransferFunction:
        """Gc G / (1 + Gc G), minimal: equals T for a correct design."""
        ng, dg = _num_den(self.G)
        nc, dc = _num_den(self.Gc)
        num = np.polymul(nc, ng)
        den = np.polyadd(np.polymul(dc, dg), num)
        n2, d2 = _cancel_common(_trim(num), _trim(den), _grid(num, den))
        return _tf(n2, d2)

    def characteristic_polynomial(self) -> np.ndarray:
        """num(Gc) num(G) + den(Gc) den(G), monic: its roots are all closed-loop modes."""
        ng, dg = _num_den(self.G)
        nc, dc = _num_den(self.Gc)
        p = _trim(np.polyadd(np.polymul(dc, dg), np.polymul(nc, ng)))
        return p / p[0]

    def closed_loop_poles(self) -> np.ndarray:
        """Every closed-loop mode: T's poles plus the stable pole-zero pairs Gc cancels in G."""
        return np.roots(self.characteristic_polynomial())

    def hidden_modes(self) -> np.ndarray:
        """Roots of characteristic polynomial / den(T): the modes cancelled between Gc and G."""
        _, dT = _num_den(self.T)
        q = _deflate(self.characteristic_polynomial(), dT / dT[0], "characteristic polynomial")
        return np.roots(q) if _deg(q) >= 1 else np.array([])

    def is_internally_stable(self) -> bool:
        return bool(np.all(self.closed_loop_poles().real < 0))


def youla_design(G: control.TransferFunction, T: control.TransferFunction, name: str = "") -> YoulaDesign:
    """Youla design Gc for plant G and desired closed loop T (eqs. 5.10-5.17).

    Parameters
    ----------
    G : control.TransferFunction
        SISO continuous-time plant.
    T : control.TransferFunction
        Desired closed loop: stable, proper, satisfying the interpolation conditions.
    name : str
        Label stored in the returned design.

    Returns
    -------
    YoulaDesign
        With minimal Y, S and Gc.

    Raises
    ------
    YoulaError
        If T is unstable or improper, violates an interpolation condition (eqs.
        5.10-5.11 at the unstable poles of G, or does not keep an unstable zero of
        G), or the resulting Y or Gc is not proper.
    """
    nG, dG = _num_den(G)
    nT, dT = _num_den(T)
    if not np.any(nG):
        raise YoulaError("the plant G is identically zero")
    if not np.any(nT):
        raise YoulaError("the closed loop T is identically zero")
    if _deg(nT) > _deg(dT):
        raise YoulaError(
            f"T is not proper (numerator degree {_deg(nT)} > denominator degree {_deg(dT)}); "
            "a realisable closed loop needs deg num(T) <= deg den(T)"
        )
    if _deg(nG) > _deg(dG):
        raise YoulaError(f"G is not proper (numerator degree {_deg(nG)} > denominator degree {_deg(dG)})")
    pT = np.roots(dT) if _deg(dT) >= 1 else np.array([])
    bad = [p for p in pT if p.real >= 0]
    if bad:
        raise YoulaError(f"T must be stable; it has poles with Re >= 0: {np.round(bad, 6).tolist()}")

    # Interpolation conditions at the unstable poles of G (eqs. 5.10-5.11): S = (dT - nT)/dT
    # needs a zero of G's multiplicity at each of them.
    nS = _trim(np.polysub(dT, nT)) if _deg(nT) <= _deg(dT) else None
    unstable_poles = _root_groups(dG, _is_unstable)
    for p, m in unstable_poles:
        c = _taylor(nS, p, m)
        scale = np.maximum(_coef_scale(dT, p, m), _coef_scale(nT, p, m))
        viol = np.abs(c) > _INTERP_RTOL * np.maximum(scale, 1e-300)
        if viol.any():
            tk = _taylor_T(nT, dT, p, m)
            conds = ", ".join(
                [f"T({_fmt(p)}) = 1 (got {_fmt(tk[0])})"]
                + [f"T^({k})({_fmt(p)}) = 0 (got {_fmt(tk[k] * math.factorial(k))})" for k in range(1, m)]
            )
            raise YoulaError(
                f"T violates the interpolation conditions (eqs. 5.10-5.11) at G's unstable pole s = {_fmt(p)} "
                f"of multiplicity {m}: internal stability needs {conds}"
            )
    # T must keep G's unstable (Re >= 0) zeros, or Y = T/G would be unstable.
    unstable_zeros = _root_groups(nG, _is_unstable)
    for z, m in unstable_zeros:
        c = _taylor(nT, z, m)
        scale = _coef_scale(nT, z, m)
        if np.any(np.abs(c) > _INTERP_RTOL * np.maximum(scale, 1e-300)):
            raise YoulaError(
                f"T must vanish at G's unstable zero s = {_fmt(z)} (multiplicity {m}) so that Y = T/G is stable; "
                f"got T({_fmt(z)}) = {_fmt(np.polyval(nT, z) / np.polyval(dT, z))}"
            )
    # Relative degree: Y = T/G is proper iff reldeg(T) >= reldeg(G).
    rel_T, rel_G = _deg(dT) - _deg(nT), _deg(dG) - _deg(nG)
    if rel_T < rel_G:
        raise YoulaError(
            f"the design is not proper: T has relative degree {rel_T} < {rel_G} of G, so Y = T/G and "
            f"Gc = T/(G S) would be improper; give T at least {rel_G} more poles than zeros"
        )

    # Structural cancellations by exact deflation.
    Du = _real_factor(unstable_poles)  # G's unstable poles (cancel against S's forced zeros)
    Nu = _real_factor(unstable_zeros)  # G's unstable zeros (cancel against T's forced zeros)
    dG_s = _deflate(dG, Du, "G's unstable poles")
    nG_s = _deflate(nG, Nu, "G's unstable zeros")
    nT_s = _deflate(nT, Nu, "T at G's unstable zeros")
    nS_s = _deflate(nS, Du, "S at G's unstable poles")

    grid = _grid(nG, dG, nT, dT)
    # Y = T/G = nT dG / (dT nG)
    nY, dY = _cancel_common(_trim(np.polymul(nT_s, dG)), _trim(np.polymul(dT, nG_s)), grid)
    # S = 1 - T = nS / dT
    nS2, dS2 = _cancel_common(nS, dT, grid)
    # Gc = T / (G S) = nT dG / (nG nS)
    nC, dC = _cancel_common(_trim(np.polymul(nT_s, dG_s)), _trim(np.polymul(nG_s, nS_s)), grid)
    if _deg(nC) > _deg(dC):
        raise YoulaError(f"Gc is not proper (numerator degree {_deg(nC)} > denominator degree {_deg(dC)})")

    Y, S, Gc = _tf(nY, dY), _tf(nS2, dS2), _tf(nC, dC)
    design = YoulaDesign(G=G, T=T, Y=Y, S=S, Gc=Gc, name=name)
    _verify(design, grid)
    return design


def _taylor_T(nT, dT, p, m) -> np.ndarray:
    """Taylor coefficients of T = nT/dT about p (series division)."""
    a, b = _taylor(nT, p, m), _taylor(dT, p, m)
    t = np.zeros(m, complex)
    for k in range(m):
        t[k] = (a[k] - np.dot(b[1 : k + 1], t[:k][::-1])) / b[0] if b[0] != 0 else np.inf
    return t


def _fmt(x: complex) -> str:
    x = complex(x)
    if abs(x.imag) <= 1e-12 * max(1.0, abs(x)):
        return f"{x.real:.6g}"
    return f"{x.real:.6g}{x.imag:+.6g}j"


def _verify(d: YoulaDesign, grid: np.ndarray) -> None:
    """Y G = T, S = 1 - T, Gc S = Y on the frequency grid (catches a wrong cancellation)."""

    def ev(tf):
        n, dd = _num_den(tf)
        return _eval(n, dd, grid)

    T, G, Y, S, Gc = (ev(x) for x in (d.T, d.G, d.Y, d.S, d.Gc))
    nT, dT = _num_den(d.T)
    S_ref = _eval(_trim(np.polysub(dT, nT)), dT, grid)  # exact coefficient difference, no 1 - T rounding
    for label, a, b in (("Y G = T", Y * G, T), ("S = 1 - T", S, S_ref), ("Gc S = Y", Gc * S, Y)):
        e = _rel_err(a, b)
        if e > 1e-7:
            raise YoulaError(f"design verification failed: {label} holds only to {e:.3g} relative")


# ------------------------------------------------------------------------- realisation


def realize(tf: control.TransferFunction) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Minimal state-space (A, B, C, D) of a proper SISO transfer function.

    The transfer function is first reduced (verified cancellation), so the
    controllable-canonical realisation python-control returns is minimal.
    """
    n, d = _num_den(tf) if tf.dt in (0, None) else (_trim(tf.num[0][0]), _trim(tf.den[0][0]))
    if _deg(n) > _deg(d):
        raise YoulaError(f"cannot realise a non-proper transfer function (degrees {_deg(n)} > {_deg(d)})")
    n, d = _cancel_common(n, d, _grid(n, d))
    sys = control.tf2ss(control.TransferFunction(n / d[0], d / d[0], tf.dt))
    A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in (sys.A, sys.B, sys.C, sys.D))
    if sys.nstates == 0:
        A, B, C = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    return A, B, C, D


def _block_diag(M: np.ndarray, n: int) -> np.ndarray:
    return np.kron(np.eye(n), M)


def tf_realization(
    tf: control.TransferFunction, n_channels: int = 1, *, time_period: float | None = None, discretization: str = "zoh"
):
    """(A, B, C, D, dt) realising ``tf`` on each of ``n_channels`` channels (tf ⊗ I_n); the Drake
    ``LinearSystem`` of these matrices is :func:`vsdrake.systems.linear.to_linear_system`.

    Parameters
    ----------
    tf : control.TransferFunction
        Proper SISO transfer function (continuous, or discrete with ``tf.dt > 0``).
    n_channels : int
        Number of identical decoupled channels; input and output have this size.
    time_period : float, optional
        If given for a continuous ``tf``, the realisation is discretised with
        ``control.c2d(..., method=discretization)`` at this period. A discrete
        ``tf`` uses its own ``dt``.

    Returns
    -------
    (A, B, C, D, dt) : minimal realisation, block-diagonal over the channels; dt = 0 for continuous time.
    """
    if not isinstance(n_channels, (int, np.integer)) or n_channels < 1:
        raise InvalidArgumentError(f"n_channels must be a positive integer; got {n_channels!r}")
    dt = 0.0
    if tf.dt not in (0, None, True):
        dt = float(tf.dt)
        if time_period is not None and not math.isclose(time_period, dt):
            raise InvalidArgumentError(f"time_period {time_period} differs from the discrete tf's dt {dt}")
    elif time_period is not None:
        if not (np.isfinite(time_period) and time_period > 0):
            raise InvalidArgumentError(f"time_period must be a positive number of seconds; got {time_period!r}")
        tf = control.c2d(tf, time_period, method=discretization)
        dt = float(time_period)
    A, B, C, D = realize(tf)
    return (
        _block_diag(A, n_channels),
        _block_diag(B, n_channels),
        _block_diag(C, n_channels),
        _block_diag(D, n_channels),
        dt,
    )


def inner_loop_model_realization(tau: float = DEFAULT_TAU_IN, n_channels: int = 1, *, with_rate: bool = False):
    """(A, B, C, D, 0) of the closed inner joint loop T_inner ⊗ I_n (the ``LinearSystem`` is
    :func:`vsdrake.systems.linear.inner_loop_model_system`).

    With ``with_rate`` the output is [q; q_dot] (size 2n): T_inner has relative
    degree 2, so q_dot = C A x has no feedthrough (what the feedback-linearisation
    state transformation, eqs. 5.44-5.46, reads).
    """
    A, B, C, D = realize(inner_loop_T(tau))
    if with_rate:
        if np.any(np.abs(C @ B) > 0) or np.any(D):
            raise YoulaError("T_inner must have relative degree >= 2 to output q_dot without feedthrough")
        C = np.vstack([C, C @ A])
        D = np.zeros((2, 1))
        # outputs stacked as [q_1..q_n, qd_1..qd_n]
        Cb = np.vstack([_block_diag(C[:1], n_channels), _block_diag(C[1:], n_channels)])
        Db = np.zeros((2 * n_channels, n_channels))
        return _block_diag(A, n_channels), _block_diag(B, n_channels), Cb, Db, 0.0
    return (
        _block_diag(A, n_channels),
        _block_diag(B, n_channels),
        _block_diag(C, n_channels),
        _block_diag(D, n_channels),
        0.0,
    )


# ---------------------------------------------------------------------------- validation


def _positive(name: str, value: float, unit: str = "") -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterRangeError(f"{name} must be a finite number > 0{unit}; got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ParameterRangeError(f"{name} must be a finite number > 0{unit}; got {value!r}")
    return v


def _angle(name: str, value: float, limit: float, *, inclusive: bool = False) -> float:
    """|value| < limit (rad), with the valid range in degrees in the message."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterRangeError(f"{name} must be a number (rad); got {value!r}") from None
    ok = np.isfinite(v) and (abs(v) <= limit if inclusive else abs(v) < limit)
    if not ok:
        br = ("[", "]") if inclusive else ("(", ")")
        raise ParameterRangeError(
            f"{name} = {v:.6g} rad ({np.rad2deg(v):.4g} deg) is out of range; valid range is "
            f"{br[0]}{-np.rad2deg(limit):.4g} deg, {np.rad2deg(limit):.4g} deg{br[1]}"
        )
    return v


# ------------------------------------------------------------------------- inner loop


def inner_loop_T(tau: float = DEFAULT_TAU_IN) -> control.TransferFunction:
    """T_inner = (3 tau s + 1) / (tau s + 1)^3 (eq. 5.14)."""
    tau = _positive("tau", tau, " s")
    return _tf([3 * tau, 1.0], np.polymul(np.polymul([tau, 1.0], [tau, 1.0]), [tau, 1.0]))


def inner_loop_design(tau: float = DEFAULT_TAU_IN) -> YoulaDesign:
    """Inner joint loop: G = 1/s^2 (eq. 5.9), T = T_inner; Gc = (3 tau s + 1)/(tau^3 s + 3 tau^2).

    Eqs. 5.15 and 5.17 print 3 tau^2 s + 1 in Y and Gc; the design itself gives
    3 tau s + 1 (see :func:`inner_loop_printed_controller`).
    """
    T = inner_loop_T(tau)
    return youla_design(_tf([1.0], [1.0, 0.0, 0.0]), T, name=f"inner loop, tau = {tau:g} s")


def inner_loop_printed_controller(tau: float = DEFAULT_TAU_IN) -> control.TransferFunction:
    """Eq. 5.17 as printed: (3 tau^2 s + 1) / (tau^3 s + 3 tau^2) — unstable loop with 1/s^2."""
    tau = _positive("tau", tau, " s")
    return _tf([3 * tau**2, 1.0], [tau**3, 3 * tau**2])


def feedforward_filter(tau_in: float = DEFAULT_TAU_IN, tau_forward: float | None = None) -> control.TransferFunction:
    """T_forward = (tau_in s + 1)^3 / ((3 tau_in s + 1)(tau_forward s + 1)^2) (eq. 5.22).

    ``tau_forward`` defaults to 0.1 tau_in (eq. 5.23). T_forward T_inner = 1/(tau_forward s + 1)^2.
    """
    tau_in = _positive("tau_in", tau_in, " s")
    tau_forward = 0.1 * tau_in if tau_forward is None else _positive("tau_forward", tau_forward, " s")
    num = np.polymul(np.polymul([tau_in, 1.0], [tau_in, 1.0]), [tau_in, 1.0])
    den = np.polymul([3 * tau_in, 1.0], np.polymul([tau_forward, 1.0], [tau_forward, 1.0]))
    return _tf(num, den)


# ------------------------------------------------------------------------- outer loops


def _zeta_omega(zeta, omega_n):
    zeta = _positive("zeta (damping ratio)", zeta)
    omega_n = _positive("omega_n", omega_n, " rad/s")
    return zeta, omega_n


def feedback_linearization_T(
    zeta: float, omega_n: float = DEFAULT_OMEGA_N, tau_ext: float | None = None
) -> control.TransferFunction:
    """T = ((wn^2 tau_ext + 2 zeta wn) s + wn^2) / ((s^2 + 2 zeta wn s + wn^2)(tau_ext s + 1)) (eq. 5.40).

    ``tau_ext`` defaults to 1/(10 omega_n) (eq. 5.41: 1/omega_n = 10 tau_ext).
    """
    zeta, wn = _zeta_omega(zeta, omega_n)
    tau_ext = 1.0 / (10.0 * wn) if tau_ext is None else _positive("tau_ext", tau_ext, " s")
    num = [wn**2 * tau_ext + 2 * zeta * wn, wn**2]
    den = np.polymul([1.0, 2 * zeta * wn, wn**2], [tau_ext, 1.0])
    return _tf(num, den)


def feedback_linearization_design(
    zeta: float, omega_n: float = DEFAULT_OMEGA_N, tau_ext: float | None = None
) -> YoulaDesign:
    """Outer loop for the feedback-linearised plant 1/s^2 (eqs. 5.37-5.43; tool: eq. 5.72).

    Gc = ((wn^2 tau_ext + 2 zeta wn) s + wn^2) / (tau_ext s + 2 zeta wn tau_ext + 1).
    """
    T = feedback_linearization_T(zeta, omega_n, tau_ext)
    return youla_design(_tf([1.0], [1.0, 0.0, 0.0]), T, name=f"feedback linearisation, zeta = {zeta:g}")


def second_order_T(zeta: float, omega_n: float = DEFAULT_OMEGA_N) -> control.TransferFunction:
    """T = wn^2 / (s^2 + 2 zeta wn s + wn^2) (eqs. 5.53, 5.77)."""
    zeta, wn = _zeta_omega(zeta, omega_n)
    return _tf([wn**2], [1.0, 2 * zeta * wn, wn**2])


def model_linearization_design(
    zeta: float, gain: float, *, tau_in: float = DEFAULT_TAU_IN, omega_n: float = DEFAULT_OMEGA_N, name: str = ""
) -> YoulaDesign:
    """Outer loop for the linearised plant G = gain * T_inner (eqs. 5.51-5.55, 5.76).

    Gc = (1/gain) (tau s + 1)^3 / (3 tau s + 1) * wn^2 / (s^2 + 2 zeta wn s).
    """
    g = float(gain)
    if not (np.isfinite(g) and g != 0):
        raise ParameterRangeError(f"the linearised plant gain must be finite and nonzero; got {gain!r}")
    G = _tf(g * np.asarray(inner_loop_T(tau_in).num[0][0]), inner_loop_T(tau_in).den[0][0])
    return youla_design(G, second_order_T(zeta, omega_n), name=name or f"model linearisation, zeta = {zeta:g}")


def camera_gain_C1(phi: float, F: float) -> float:
    """C1^S = F / cos^2(phi) (eq. 5.49), the camera model's slope at q_V = 0."""
    phi = _angle("phi", phi, np.pi / 2)
    F = _positive("F", F)
    return F / math.cos(phi) ** 2


def tool_gain_K1(q_V_bar: float, L_VT: float, L_t: float, F: float) -> float:
    """K1^S = F (1 + tan^2 q_V) (L_VT L_t - L_t^2) / (L_VT - L_t)^2 (eq. 5.74), slope at q_T = 0."""
    q_V_bar = _angle("q_V_bar", q_V_bar, np.pi / 2)
    L_VT, L_t, F = _positive("L_VT", L_VT, " m"), _positive("L_t", L_t, " m"), _positive("F", F)
    if L_t >= L_VT:
        raise ParameterRangeError(f"need L_t < L_VT (the tool cannot reach the camera); got L_t = {L_t}, L_VT = {L_VT}")
    return F * (1 + math.tan(q_V_bar) ** 2) * (L_VT * L_t - L_t**2) / (L_VT - L_t) ** 2


def model_linearization_visual_design(
    zeta: float, phi: float, *, F: float = 2.8, tau_in: float = DEFAULT_TAU_IN, omega_n: float = DEFAULT_OMEGA_N
) -> YoulaDesign:
    """Visual-system outer loop with the model linearised at q_V = 0 (eqs. 5.48-5.55)."""
    C1 = camera_gain_C1(phi, F)
    return model_linearization_design(
        zeta, C1, tau_in=tau_in, omega_n=omega_n, name=f"model linearisation (visual), zeta = {zeta:g}"
    )


def model_linearization_tool_design(
    zeta: float,
    q_V_bar: float,
    *,
    L_VT: float = 4.2,
    L_t: float = 0.135,
    F: float = 2.8,
    tau_in: float = DEFAULT_TAU_IN,
    omega_n: float = DEFAULT_OMEGA_N,
) -> YoulaDesign:
    """Tool-system outer loop with the model linearised at q_T = 0 (eqs. 5.73-5.77)."""
    K1 = tool_gain_K1(q_V_bar, L_VT, L_t, F)
    return model_linearization_design(
        zeta, K1, tau_in=tau_in, omega_n=omega_n, name=f"model linearisation (tool), zeta = {zeta:g}"
    )
