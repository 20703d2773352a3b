"""The bounds of the numeric options: every option of this name, in every scenario, lies within its bound.

:func:`vsdrake.config.from_dict` (so ``Scenario.configure``: ``vsdrake run --set``, scenario files, sweeps,
:func:`vsdrake.run`) checks each option named in :data:`OPTION_BOUNDS` and refuses a value outside it with
the bound and its reason in the message. A bound keeps a run finite in time and memory, or inside the
physics the model was built for; it is never a tuning choice. An option that is a list (``zetas``,
``d_q_deg``) has each element checked.

The rates behind the time bounds: the controller is a Python LeafSystem updated every ``controller_period``
(about 0.3 ms of wall time per update, issue 17), the plant is integrated with error control, and the
loggers sample at 1 kHz. One simulated hour is therefore already a run of hours and 3.6 M samples per
logged channel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Bound", "OPTION_BOUNDS", "bound_message"]


@dataclass(frozen=True)
class Bound:
    """``low < x <= high`` (``closed_low``: ``low <= x``); ``unit`` and ``why`` go into the message."""

    low: float
    high: float
    unit: str = ""
    why: str = ""
    closed_low: bool = False

    def holds(self, x: float) -> bool:
        return (self.low <= x if self.closed_low else self.low < x) and x <= self.high

    def text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        low, high = (f"{x}" if isinstance(x, int) else f"{x:g}" for x in (self.low, self.high))
        return f"{'[' if self.closed_low else '('}{low}, {high}]{unit}"


_HOUR = 3600.0
_SIM_TIME = Bound(0.0, _HOUR, "s", "one simulated hour is already hours of wall time and 3.6 M logged samples")
_TIME_CONSTANT = Bound(
    1e-4,
    10.0,
    "s",
    "a loop time constant; 0.1 ms is 1/20 of the 2 ms controller period and 1/33 of the motors' L/R = 3.3 ms",
    closed_low=True,
)
_ANGLE = Bound(-360.0, 360.0, "deg", "one turn either way; Table A.2's joint ranges are within +-400 deg", True)
_FRAMES = Bound(1, 1000, "frames", "1000 frames are 33 s of the ZED 2 at 30 fps, more than any run", True)

#: Option name -> its bound (the same name means the same quantity in every scenario).
OPTION_BOUNDS: dict[str, Bound] = {
    "duration": _SIM_TIME,
    "stage2_duration": _SIM_TIME,
    "stage3_duration": _SIM_TIME,
    "max_search_time": _SIM_TIME,
    "lost_timeout": _SIM_TIME,
    "camera_cut_s": Bound(0.0, _HOUR, "s", "a time inside the longest run", closed_low=True),
    "controller_period": Bound(
        1e-5,
        0.1,
        "s",
        "below 10 us the Python controller's 1e5 updates per simulated second run ~30x slower than real time; "
        "above 0.1 s (10 tau_in) the sampled controller no longer realises the continuous design of eq. 6.14",
        closed_low=True,
    ),
    "camera_fps": Bound(
        0.0, 1000.0, "fps", "the ZED 2 films at <= 100 fps; 1000 fps is one frame per 1 kHz inner-loop step"
    ),
    "log_period": Bound(1e-5, 1.0, "s", "10 us to 1 s per logged sample (memory: samples = duration / period)", True),
    "max_step": Bound(1e-6, 1.0, "s", "an integrator step between 1 us and 1 s", closed_low=True),
    "accuracy": Bound(1e-12, 0.5, "", "a relative integration accuracy; 1e-12 is at double precision", True),
    "tau": _TIME_CONSTANT,
    "tau_in": _TIME_CONSTANT,
    "tau_ext": _TIME_CONSTANT,
    "tau_forward": _TIME_CONSTANT,
    "switch_time_constant": _TIME_CONSTANT,
    "zeta": Bound(
        0.0,
        100.0,
        "",
        "eq. 6.14's damping ratio; at zeta = 100 the slow outer pole omega_n (zeta - sqrt(zeta^2 - 1)) is "
        "already omega_n / 200 (a settling time of 80 s at omega_n = 10 rad/s)",
    ),
    "zetas": Bound(0.0, 100.0, "", "the SISO design's damping ratios (as zeta: at 100 the slow pole is omega_n / 200)"),
    "omega_n": Bound(0.0, 1000.0, "rad/s", "the outer loop's natural frequency, below the 1 kHz inner loop's rate"),
    "average_frames": _FRAMES,
    "max_average_frames": _FRAMES,
    "reference_frames": _FRAMES,
    "resolution": Bound(
        0.005, 1.0, "m", "the camera-search lattice spacing: 5 mm already gives 125x the 25 mm lattice's nodes", True
    ),
    "seed": Bound(0, 2**32 - 1, "", "numpy's SeedSequence takes a non-negative integer; 32 bits suffice", True),
    "q_start_deg": _ANGLE,
    "q_target_deg": _ANGLE,
    "q_start_offset_deg": _ANGLE,
    "start_offset_deg": _ANGLE,
    "start_deg": _ANGLE,
    "d_q_deg": _ANGLE,
    "q_V_deg": _ANGLE,
    "q_T_deg": _ANGLE,
    "q_V_bar_deg": _ANGLE,
    "q_T_target_deg": _ANGLE,
    "d_deg": _ANGLE,
    "phi_deg": _ANGLE,
}


def _numbers(value):
    """The numbers in ``value`` (a number, or a possibly nested list of them); other values are skipped."""
    if isinstance(value, bool):
        return
    if isinstance(value, (int, float)):
        yield value
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from _numbers(v)


def bound_message(name: str, value, path: str) -> str | None:
    """Why ``value`` of option ``name`` is out of its bound (None when it is within, or unbounded)."""
    bound = OPTION_BOUNDS.get(name)
    if bound is None:
        return None
    for x in _numbers(value):
        if not (math.isfinite(x) and bound.holds(x)):
            return f"{path} must be in {bound.text()} ({bound.why}); got {x!r}"
    return None
