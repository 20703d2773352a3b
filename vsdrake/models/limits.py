"""Actuator limits of the IRB 4600 joints: ``limits: ideal | irb4600`` (docs/limits.md).

The dissertation's inner loop (chapter 5) has no limit at all. :data:`IRB4600_LIMITS`
are labelled *estimates* for the IRB 4600-45/2.05 with Table A.4's motor and gearing
on every axis (ABB publishes axis speeds, not joint torques or motor ratings); every
number's source or derivation is in docs/limits.md, and ``tests/models/test_limits.py``
recomputes them from the MultibodyPlant.

:func:`saturate_motor` is the drive's saturation (pure numpy, vectorised over joints):
a current (= joint torque) limit, the speed supervision that cuts the current at the
axis speed, and the supply voltage limit, in that order. The plant input u of
eq. (3.112) is proportional to the armature voltage, u = N K_m V / R, and the back-emf
term N^2 K_m^2 / R q_dot is in the plant's joint damping, so the current is
i = (V - K_m N q_dot) / R and the electrical joint torque N K_m i.

The armature inductance (eq. 3.100, which eq. 3.108 drops: L/R = 3.3 ms, a third of tau_in) is kept by
:func:`drive_current`: the drive is an ideal current controller whose voltage V = R i + L di/dt + K_m N q_dot
is bounded by the supply, so the current follows its command exactly unless that takes more than +-V_max, and
then slews along the RL circuit's response to the full supply voltage. The loops' drive blocks anchor it at
the start of every integrator step (vsdrake.systems.inner_loop; docs/limits.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vsdrake.errors import VsdrakeError
from vsdrake.models.irb4600 import IRB4600_ACTUATOR, IRB4600_MAX_SPEED_DEG_S, ActuatorParameters, motor_electrics

__all__ = [
    "LimitsError",
    "JointLimits",
    "LimitsSpec",
    "LIMIT_PRESETS",
    "IRB4600_LIMITS",
    "IRB4600_RATED_PAYLOAD_KG",
    "IRB4600_GRAVITY_TORQUE_NM",
    "IRB4600_MAX_INERTIA_KGM2",
    "PEAK_TO_CONTINUOUS",
    "PLANNING_MARGIN",
    "JERK_RISE_S",
    "continuous_torque",
    "resolve_limits",
    "saturate_motor",
    "drive_current",
    "holding_current",
    "limit_fractions",
]


class LimitsError(VsdrakeError, ValueError):
    """An invalid actuator-limits specification."""


#: Rated payload of the IRB 4600-45/2.05 (kg), ABB's product name.
IRB4600_RATED_PAYLOAD_KG = 45.0
#: Largest static gravity torque per joint (N m) over the Table A.2 ranges with the rated payload at the
#: ee frame, computed from the MultibodyPlant (tests/models/test_limits.py recomputes it; docs/limits.md).
IRB4600_GRAVITY_TORQUE_NM = (0.0, 3270.2, 910.1, 6.6, 60.9, 6.6)
#: Largest diagonal entry of each joint's M(q) (kg m^2, reflected rotor inertia J_m N^2 = 5938.8 included) over
#: the same grid, with the rated payload (tests/models/test_limits.py recomputes it).
IRB4600_MAX_INERTIA_KGM2 = (6486.6, 6358.7, 6029.1, 5940.1, 5939.7, 5939.3)
#: Peak / continuous rating of the servo motor (a stated assumption, docs/limits.md).
PEAK_TO_CONTINUOUS = 3.0
#: Width of the drives' speed supervision, as a fraction of the axis speed (docs/limits.md).
SPEED_BAND_FRACTION = 0.02
#: Time (s) over which the reference governor may ramp the acceleration from 0 to its limit (its jerk limit is
#: acceleration / JERK_RISE_S): 5 tau_in, so the inner loop (tau_in = 0.01 s) follows the ramps.
JERK_RISE_S = 0.05
#: Fraction of the speed and acceleration limits the reference governor and the feedforward plan for: the rest is
#: the inner loop's headroom (joint coupling, Coriolis terms, tracking error); docs/limits.md.
PLANNING_MARGIN = 0.8


@dataclass(frozen=True)
class JointLimits:
    """Per-joint actuator limits (SI units; arrays of 6, camera-robot and tool-robot joints alike).

    Attributes
    ----------
    name : str
    speed : ndarray (6,)
        Axis speed limits (rad/s), enforced by the drives' speed supervision.
    torque : ndarray (6,)
        Joint torque limits N K_m i_max (N m).
    current : ndarray (6,)
        Motor current limits (A); the drive applies min(current, torque / (N K_m)).
    voltage : ndarray (6,)
        Armature voltage limits (V).
    acceleration : ndarray (6,) or None
        Joint acceleration limits (rad/s^2) for the reference governor and the feedforward's time
        parameterisation; None: the governor and planners use the torque limit alone (planners that need
        an acceleration bound raise).
    speed_band : ndarray (6,)
        Below the speed limit by this much (rad/s) the supervision starts to cut the current.
    actuator : ActuatorParameters
        The motor and gear (Table A.4).
    """

    name: str
    speed: np.ndarray
    torque: np.ndarray
    current: np.ndarray
    voltage: np.ndarray
    acceleration: np.ndarray | None = None
    speed_band: np.ndarray | None = None
    actuator: ActuatorParameters = IRB4600_ACTUATOR

    def __post_init__(self):
        n = np.asarray(self.speed).size
        for name in ("speed", "torque", "current", "voltage"):
            v = np.asarray(getattr(self, name), float)
            if v.ndim != 1 or v.size != n or n < 1 or not np.all(v > 0) or not np.all(np.isfinite(v)):
                raise LimitsError(
                    f"limits.{name} must be one finite positive value per joint; got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, v)
        if self.acceleration is not None:
            a = np.asarray(self.acceleration, float)
            if a.shape != (n,) or not np.all(a > 0) or not np.all(np.isfinite(a)):
                raise LimitsError(f"limits.acceleration must be None or {n} finite positive values; got {a!r}")
            object.__setattr__(self, "acceleration", a)
        band = SPEED_BAND_FRACTION * self.speed if self.speed_band is None else np.asarray(self.speed_band, float)
        if band.shape != (n,) or not np.all(band > 0) or not np.all(band < self.speed):
            raise LimitsError(f"limits.speed_band must be one value per joint in (0, speed); got {band!r}")
        object.__setattr__(self, "speed_band", band)

    @property
    def current_effective(self) -> np.ndarray:
        """The current the drive allows per joint: min(current, torque / (N K_m)) (A)."""
        a = self.actuator
        return np.minimum(self.current, self.torque / (a.N * a.K_m))

    def _mapped(self, f) -> "JointLimits":
        """These limits with ``f`` applied to every per-joint array (checked again)."""
        arrays = ("speed", "torque", "current", "voltage", "acceleration", "speed_band")
        return replace(self, **{k: None if getattr(self, k) is None else f(getattr(self, k)) for k in arrays})

    def tiled(self, n_robots: int) -> "JointLimits":
        """The same limits for ``n_robots`` arms (arrays of 6 n_robots)."""
        return self._mapped(lambda v: np.tile(v, n_robots))

    def joints(self, index) -> "JointLimits":
        """The limits of the joints ``index`` (an int or a sequence), e.g. ``joints(0)`` for axis 1 alone."""
        i = np.atleast_1d(index)
        return self._mapped(lambda v: v[i])

    def as_dict(self) -> dict:
        """The limits in the units of the YAML block (deg/s, N m, A, V, deg/s^2)."""
        return {
            "preset": self.name,
            "speed_deg_s": np.rad2deg(self.speed).round(6).tolist(),
            "torque_nm": self.torque.round(6).tolist(),
            "current_a": self.current.round(6).tolist(),
            "voltage_v": self.voltage.round(6).tolist(),
            "acceleration_deg_s2": None if self.acceleration is None else np.rad2deg(self.acceleration).tolist(),
        }


def continuous_torque(actuator: ActuatorParameters = IRB4600_ACTUATOR) -> np.ndarray:
    """Per axis, the joint torque to run at ABB's axis speed against Table A.4's motor damping while holding
    the rated payload: max |g_k| + B_m N^2 omega_max,k (N m)."""
    a = actuator
    speed = np.deg2rad(np.asarray(IRB4600_MAX_SPEED_DEG_S, float))
    return np.asarray(IRB4600_GRAVITY_TORQUE_NM) + a.B_m * a.N**2 * speed


def _irb4600_limits(actuator: ActuatorParameters = IRB4600_ACTUATOR) -> JointLimits:
    """The derivation of docs/limits.md, in code.

    - speed: ABB's axis speeds (product specification of the IRB 4600-45/2.05);
    - continuous current: Table A.4 puts one motor type on every axis, so its continuous rating is the
      largest :func:`continuous_torque` of any axis (axis 6: 360 deg/s against B_m N^2) over N K_m; peak
      current PEAK_TO_CONTINUOUS times it; joint torque N K_m i_peak;
    - voltage: the corner point of the fastest axis, V = K_m N omega_max + R i_peak (one drive supply for
      all axes: full peak torque at any axis's top speed);
    - acceleration: what the peak torque guarantees in every pose with the rated payload and at every speed
      up to the limit, (torque - continuous_torque_k) / max M_kk (IRB4600_MAX_INERTIA_KGM2).
    """
    a = actuator
    speed = np.deg2rad(np.asarray(IRB4600_MAX_SPEED_DEG_S, float))
    i_cont = continuous_torque(a).max() / (a.N * a.K_m)
    i_peak = PEAK_TO_CONTINUOUS * i_cont
    v = a.K_m * a.N * speed.max() + a.R * i_peak
    torque = a.N * a.K_m * i_peak
    acceleration = (torque - continuous_torque(a)) / np.asarray(IRB4600_MAX_INERTIA_KGM2)
    return JointLimits(
        name="irb4600",
        speed=speed,
        torque=np.full(6, torque),
        current=np.full(6, i_peak),
        voltage=np.full(6, v),
        acceleration=acceleration,
        actuator=a,
    )


#: The labelled IRB 4600 estimates (docs/limits.md).
IRB4600_LIMITS = _irb4600_limits()
#: Named limit models: ``ideal`` (the dissertation's, no limit) and ``irb4600``.
LIMIT_PRESETS = {"ideal": None, "irb4600": IRB4600_LIMITS}


@dataclass
class LimitsSpec:
    """The ``limits:`` YAML block: a preset, any of whose numbers may be overridden.

    ``limits: irb4600`` is short for ``limits: {preset: irb4600}``. Units: deg/s, N m, A, V, deg/s^2; a
    scalar applies to all six joints. Without ``acceleration_deg_s2``, changed speed / torque / current ratings
    re-derive the acceleration limits by the preset's rule (what the torque left after the payload's gravity and
    the damping at the axis speed gives the worst-case inertia; docs/limits.md).
    """

    preset: str = "irb4600"
    speed_deg_s: float | list[float] | None = None
    torque_nm: float | list[float] | None = None
    current_a: float | list[float] | None = None
    voltage_v: float | list[float] | None = None
    acceleration_deg_s2: float | list[float] | None = None

    def __post_init__(self):
        if self.preset not in LIMIT_PRESETS:
            raise LimitsError(f"limits.preset must be one of {sorted(LIMIT_PRESETS)}; got {self.preset!r}")
        overrides = [self.speed_deg_s, self.torque_nm, self.current_a, self.voltage_v, self.acceleration_deg_s2]
        if self.preset == "ideal" and any(v is not None for v in overrides):
            raise LimitsError("limits.preset 'ideal' has no limit to override; use preset 'irb4600'")
        resolve_limits(self)  # every number checked here, once


def _six(name, value, scale=1.0):
    try:
        v = np.asarray(value, float) * scale
    except (TypeError, ValueError):
        raise LimitsError(f"limits.{name} must be one number or 6 numbers; got {value!r}") from None
    if v.ndim == 0:
        v = np.full(6, float(v))
    if v.shape != (6,):
        raise LimitsError(f"limits.{name} must be one number or 6 numbers; got {value!r}")
    return v


def resolve_limits(spec) -> JointLimits | None:
    """``"ideal"`` / ``None`` -> None (no limit); ``"irb4600"`` or a :class:`LimitsSpec` -> :class:`JointLimits`."""
    if spec is None:
        return None
    if isinstance(spec, JointLimits):
        return spec
    if isinstance(spec, str):
        if spec not in LIMIT_PRESETS:
            raise LimitsError(f"limits must be one of {sorted(LIMIT_PRESETS)} or a limits mapping; got {spec!r}")
        return LIMIT_PRESETS[spec]
    if not isinstance(spec, LimitsSpec):
        raise LimitsError(f"limits must be a preset name or a LimitsSpec; got {type(spec).__name__}")
    base = LIMIT_PRESETS[spec.preset]
    if base is None:
        return None
    deg = math.pi / 180.0
    kw = {}
    for key, attr, scale in (
        ("speed_deg_s", "speed", deg),
        ("torque_nm", "torque", 1.0),
        ("current_a", "current", 1.0),
        ("voltage_v", "voltage", 1.0),
        ("acceleration_deg_s2", "acceleration", deg),
    ):
        value = getattr(spec, key)
        kw[attr] = getattr(base, attr) if value is None else _six(key, value, scale)
    overridden = any(getattr(spec, key) is not None for key in ("speed_deg_s", "torque_nm", "current_a", "voltage_v"))
    overridden = overridden or spec.acceleration_deg_s2 is not None
    if spec.acceleration_deg_s2 is None and any(
        getattr(spec, key) is not None for key in ("speed_deg_s", "torque_nm", "current_a")
    ):  # the acceleration the changed ratings guarantee, by the preset's own rule (docs/limits.md)
        a = base.actuator
        torque = np.minimum(kw["torque"], a.N * a.K_m * kw["current"])
        needed = np.asarray(IRB4600_GRAVITY_TORQUE_NM) + a.B_m * a.N**2 * kw["speed"]
        kw["acceleration"] = (torque - needed) / np.asarray(IRB4600_MAX_INERTIA_KGM2)
        if np.any(kw["acceleration"] <= 0):
            bad = np.flatnonzero(kw["acceleration"] <= 0) + 1
            raise LimitsError(
                f"limits: the torque left at joints {bad.tolist()} cannot hold the rated payload at the axis speed "
                f"(it needs {np.round(needed[bad - 1], 1).tolist()} N m: gravity plus the motor damping B_m N^2 "
                "times the speed); give more torque_nm / current_a, a lower speed_deg_s, or acceleration_deg_s2"
            )
    return JointLimits(name=f"{spec.preset} (overridden)" if overridden else spec.preset, **kw)


def drive_current(i_target, i_prev, dt, q_dot, limits: JointLimits):
    """The armature current ``dt`` after ``i_prev`` under a current controller whose voltage saturates, per joint.

    Eq. (3.100) with L kept: L di/dt = V - R i - K_m N q_dot. With V held over [0, dt] (and q_dot, so the back
    emf, which changes on the mechanical time scale, not in a step) the current is
    i(dt) = i_inf + (i_prev - i_inf) exp(-dt R/L), i_inf = (V - K_m N q_dot)/R: monotone in V, so the currents
    reachable with |V| <= V_max lie between those of -V_max and +V_max. The drive reaches ``i_target`` if it is
    in that window (an ideal current loop), else the window's edge (it slews at the full supply voltage).

    Returns ``(i, V)``: the current and the constant voltage that takes i_prev to it in dt,
    V = K_m N q_dot + R (i - i_prev d)/(1 - d), d = exp(-dt R/L), i.e. R i + L di/dt + K_m N q_dot averaged over
    the interval; at dt = 0 the current cannot move (i = i_prev) and V is R i + K_m N q_dot.
    """
    a = limits.actuator
    i_target = np.asarray(i_target, float)
    i_prev = np.asarray(i_prev, float)
    emf = a.K_m * a.N * np.asarray(q_dot, float)
    if dt <= 0:
        return i_prev.copy(), a.R * i_prev + emf
    d = math.exp(-dt * a.R / a.L)
    i_hi = (limits.voltage - emf) / a.R * (1 - d) + i_prev * d
    i_lo = (-limits.voltage - emf) / a.R * (1 - d) + i_prev * d
    i = np.clip(i_target, i_lo, i_hi)
    V = emf + a.R * (i - i_prev * d) / (1 - d)
    V = np.where(i == i_hi, limits.voltage, np.where(i == i_lo, -limits.voltage, V))  # exactly the supply
    return i, V


def holding_current(u_hold, q_dot, limits: JointLimits):
    """The armature current that applies the plant input ``u_hold`` at speed ``q_dot``, within the drive's current
    window: i = (u - N^2 K_m^2 / R q_dot)/(N K_m) (eq. 3.112), clipped like :func:`saturate_motor` clips it. The
    drive blocks start from it (the current that held the robot before the run)."""
    a = limits.actuator
    u_hold = np.asarray(u_hold, float)
    _, i, _ = motor_electrics(u_hold, q_dot, a)
    return _current_window(i, np.asarray(q_dot, float), limits)


def _current_window(i_cmd, q_dot, limits: JointLimits):
    """|i| <= current_effective, cut linearly to 0 over ``speed_band`` below the speed limit (braking above it)."""
    i_max = limits.current_effective
    up = np.clip((limits.speed - q_dot) / limits.speed_band, -1.0, 1.0)
    down = np.clip((limits.speed + q_dot) / limits.speed_band, -1.0, 1.0)
    return np.clip(i_cmd, -i_max * down, i_max * up)


def saturate_motor(u_cmd, q_dot, limits: JointLimits, *, i_prev=None, dt: float = 0.0):
    """The drive's saturation of the commanded plant input (eq. 3.112's u = N K_m V / R), per joint.

    Returns ``(u, V, i, active)``: the applied input, the armature voltage and current, and a boolean
    array that is True where a limit changed the command (elsewhere u is u_cmd exactly). Order: the current window
    (|i| <= current_effective, cut linearly to 0 over ``speed_band`` below the speed limit, braking above
    it), then the supply voltage:

    - ``i_prev`` None (eq. 3.108, L neglected): |V| <= voltage with V = R i + K_m N q_dot (the supply wins where
      the two disagree);
    - ``i_prev`` given, the current ``dt`` s earlier: :func:`drive_current`, |R i + L di/dt + K_m N q_dot| <= voltage
      (eq. 3.100). V then includes L di/dt.
    """
    a = limits.actuator
    u_cmd = np.asarray(u_cmd, float)
    q_dot = np.asarray(q_dot, float)
    k = a.K_m * a.N
    emf = k * q_dot
    V_cmd, i_cmd, _ = motor_electrics(u_cmd, q_dot, a)
    i = _current_window(i_cmd, q_dot, limits)
    if i_prev is None:
        V_free = emf + a.R * i
        V = np.clip(V_free, -limits.voltage, limits.voltage)
        active = (i != i_cmd) | (V != V_free)
        i = np.where(active, (V - emf) / a.R, i_cmd)
        u = np.where(active, k * V / a.R, u_cmd)  # the command itself where nothing limits it (bit for bit)
        return u, np.where(active, V, V_cmd), i, active
    i, V = drive_current(i, i_prev, dt, q_dot, limits)
    active = i != i_cmd
    u = np.where(active, k * (emf + a.R * i) / a.R, u_cmd)
    return u, V, np.where(active, i, i_cmd), active


def limit_fractions(q_dot, u, limits: JointLimits, *, peak_voltage=None) -> dict:
    """Peak |q_dot|, |joint torque N K_m i|, |i| and |V| over a run as fractions of the limits (arrays (T, n); the
    limits are repeated for n a multiple of their joints, e.g. both arms).

    ``peak_voltage`` (n,): the drives' own largest |V| per joint (their ``peak_voltage`` output: L di/dt included,
    exact at every integrator step). Without it |V| is R i + K_m N q_dot from the samples (eq. 3.108, L neglected):
    the ideal runs' currents jump at every controller step, where L di/dt would be an impulse.
    """
    a = limits.actuator
    q_dot = np.atleast_2d(np.asarray(q_dot, float))
    u = np.atleast_2d(np.asarray(u, float))
    n = q_dot.shape[1]
    if n % limits.speed.size:
        raise LimitsError(f"{n} joints do not match limits of {limits.speed.size} joints (or a whole number of arms)")
    lim = limits.tiled(n // limits.speed.size) if n != limits.speed.size else limits
    V, i, _ = motor_electrics(u, q_dot, a)
    torque = a.K_m * a.N * i
    return {
        "speed": (np.abs(q_dot).max(axis=0) / lim.speed).tolist(),
        "torque": (np.abs(torque).max(axis=0) / lim.torque).tolist(),
        "current": (np.abs(i).max(axis=0) / lim.current).tolist(),
        "voltage": (
            (np.abs(V).max(axis=0) if peak_voltage is None else np.asarray(peak_voltage)) / lim.voltage
        ).tolist(),
    }
