"""Small, deterministic helpers for writing URDF/SDFormat text (no Drake).

Numbers are printed with 15 significant digits after snapping round-off
noise to zero, so a fresh generation reproduces the committed model files
byte for byte and every pose round-trips to well below 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsdrake.errors import InvalidArgumentError

__all__ = [
    "fmt",
    "fmt_vec",
    "rot_x",
    "rot_y",
    "rot_z",
    "transform",
    "rpy_from_rotation",
    "Rgba",
    "escape_comment",
]

_SNAP = 1e-13


def fmt(x: float) -> str:
    """A float as text: 15 significant digits, no ``-0``, no ``6e-17`` noise."""
    x = float(x)
    if not math.isfinite(x):
        raise InvalidArgumentError(f"cannot write a non-finite number ({x!r}) into a model file")
    if abs(x) < _SNAP:
        return "0"
    # Snap values that are integers up to round-off (e.g. 0.9999999999999999).
    r = round(x)
    if r != 0 and abs(x - r) < _SNAP * max(1.0, abs(x)):
        x = float(r)
    s = f"{x:.15g}"
    return "0" if s in ("-0", "0") else s


def fmt_vec(v) -> str:
    """A vector as space-separated :func:`fmt` numbers."""
    return " ".join(fmt(x) for x in np.asarray(v, dtype=float).ravel())


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def transform(R=None, p=None) -> np.ndarray:
    """4x4 homogeneous transform from a rotation and a translation."""
    X = np.eye(4)
    if R is not None:
        X[:3, :3] = R
    if p is not None:
        X[:3, 3] = p
    return X


def rpy_from_rotation(R) -> np.ndarray:
    """Roll-pitch-yaw (URDF/SDFormat convention R = Rz(y) Ry(p) Rx(r)) of a rotation."""
    R = np.asarray(R, dtype=float)
    sp = -R[2, 0]
    if abs(sp) > 1.0 - 1e-12:  # gimbal lock: put everything in yaw
        pitch = math.copysign(math.pi / 2, sp)
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    else:
        pitch = math.asin(sp)
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


@dataclass(frozen=True)
class Rgba:
    """A colour; ``str()`` gives the ``r g b a`` text of URDF/SDFormat."""

    r: float
    g: float
    b: float
    a: float = 1.0

    def __str__(self) -> str:
        return fmt_vec([self.r, self.g, self.b, self.a])

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.r, self.g, self.b, self.a)


def escape_comment(text: str) -> str:
    """Make ``text`` safe inside an XML comment (no ``--``)."""
    return text.replace("--", "- -")
