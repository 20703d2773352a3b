"""The reference scene: both robots, the stereo camera, tool and markers (docs/scene.md).

Pure numpy (no Drake). Frames, in monogram notation:

- ``W`` = ``V``: the camera robot's D-H base frame (V-bar), floor level, z up.
- ``T``: the tool robot's D-H base frame (T-bar); X_VT = translation(L_VT, 0, 0), eq. (3.145).
- ``E``: a robot's ``ee`` frame (D-H frame 6).
- ``C``: the stereo camera frame (baseline centre, z optical axis), X_EC =
  translation(0, 0, L_CE) (eq. 3.120, see docs/errata.md for the sign).
- ``Te``: the tool robot's ``ee`` frame, in which the tool markers I_k are fixed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from vsdrake.config import ConfigError, load_yaml
from vsdrake.errors import InvalidArgumentError
from vsdrake.kinematics import IRB4600, inverse_kinematics
from vsdrake.resources import data_dir

__all__ = [
    "CameraPlacement",
    "ToolConfig",
    "Scene",
    "load_scene",
    "DEFAULT_SCENE_PATH",
    "look_at",
    "translation",
]

DEFAULT_SCENE_PATH = data_dir("models") / "scene.yaml"


def translation(p) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = p
    return X


def look_at(p_WC, p_WT) -> np.ndarray:
    """X_WC of a camera at ``p_WC`` whose optical axis (+z) passes through ``p_WT``.

    The camera x axis (baseline) is horizontal, y = z x x points downward in the image.
    """
    p_WC = np.asarray(p_WC, float)
    z = np.asarray(p_WT, float) - p_WC
    n = np.linalg.norm(z)
    if n == 0:
        raise InvalidArgumentError("look_at target coincides with the camera position")
    z /= n
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-9:  # looking straight down/up: baseline along +y of W
        x = np.array([0.0, 1.0, 0.0]) if z[2] < 0 else np.array([0.0, -1.0, 0.0])
        x = x - z * (x @ z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x, y, z])
    X[:3, 3] = p_WC
    return X


def _vec3(v, name):
    try:
        a = np.asarray(v, float)
    except (TypeError, ValueError):  # not numbers at all: the same message as a wrong shape
        a = np.full(1, np.nan)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be three finite numbers; got {v!r}")
    return a


@dataclass
class CameraPlacement:
    """Nominal camera pose q-bar_V, given as camera centre and a look-at point (V frame)."""

    position: list[float] = field(default_factory=lambda: [1.6, 0.0, 1.45])
    look_at: list[float] = field(default_factory=lambda: [2.87, 0.0, 0.05])

    def __post_init__(self):
        _vec3(self.position, "camera.position")
        _vec3(self.look_at, "camera.look_at")


#: Named tool marker layouts (positions of I1, I2 and I3 in the tool ee frame, m; docs/scene.md).
#:
#: - ``constellation`` (the reference scene's): three off-axis markers on radial arms on the camera
#:   side of the shaft (+y of the tool frame faces the camera at the target), so neither the shaft
#:   nor an arm lies in front of a marker; rank 6, 40 mm apart across and 70 mm along the tool.
#: - ``dissertation``: section 6.1's two markers on the tool axis; J_H has rank 5 (rotation about
#:   the axis is unseen) and the shaft hides ~30 % of each disc (docs/errata.md V3, V11).
TOOL_LAYOUTS = {
    "constellation": {
        "markers": [[-0.04, 0.03, 0.045], [0.04, 0.03, 0.115]],
        "third_marker": [0.04, 0.03, 0.045],
        "use_third_marker": True,
    },
    "dissertation": {
        "markers": [[0.0, 0.0, 0.0635], [0.0, 0.0, 0.115]],
        "third_marker": [0.04, 0.0, 0.0635],
        "use_third_marker": False,
    },
}


@dataclass
class ToolConfig:
    """Screwdriver of length L_tool along the ee approach axis, with fiducials (section 6.1).

    The defaults are the ``constellation`` layout of :data:`TOOL_LAYOUTS`; :meth:`with_layout`
    switches to a named one (``"dissertation"``: section 6.1's two on-axis markers).
    """

    length: float = 0.127
    markers: list[list[float]] = field(
        default_factory=lambda: [list(m) for m in TOOL_LAYOUTS["constellation"]["markers"]]
    )
    third_marker: list[float] = field(default_factory=lambda: list(TOOL_LAYOUTS["constellation"]["third_marker"]))
    use_third_marker: bool = True
    target_rotation: list[list[float]] = field(default_factory=lambda: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]])

    def __post_init__(self):
        if not self.length > 0:
            raise ConfigError(f"tool.length must be > 0 m; got {self.length}")
        if len(self.markers) != 2:
            raise ConfigError(f"tool.markers must list exactly two points (I1, I2); got {len(self.markers)}")
        for i, m in enumerate(self.markers):
            _vec3(m, f"tool.markers[{i}]")
        _vec3(self.third_marker, "tool.third_marker")
        R = np.asarray(self.target_rotation, float)
        if R.shape != (3, 3) or np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
            raise ConfigError("tool.target_rotation must be a 3x3 proper rotation matrix [n s a]")

    def with_layout(self, name: str) -> "ToolConfig":
        """This tool with the markers of the named layout (a key of :data:`TOOL_LAYOUTS`)."""
        if name not in TOOL_LAYOUTS:
            raise ConfigError(f"tool layout must be one of {sorted(TOOL_LAYOUTS)}; got {name!r}")
        layout = TOOL_LAYOUTS[name]
        return replace(
            self,
            markers=[list(m) for m in layout["markers"]],
            third_marker=list(layout["third_marker"]),
            use_third_marker=layout["use_third_marker"],
        )

    @property
    def layout(self) -> str | None:
        """The name of the layout these markers are (None for a custom one)."""
        for name, layout in TOOL_LAYOUTS.items():
            if (
                np.allclose(self.markers, layout["markers"])
                and self.use_third_marker == layout["use_third_marker"]
                and (not self.use_third_marker or np.allclose(self.third_marker, layout["third_marker"]))
            ):
                return name
        return None

    @property
    def p_TeI(self) -> np.ndarray:
        """Tool marker positions in the tool ee frame, (2, 3) or (3, 3) with the third marker."""
        pts = [list(m) for m in self.markers]
        if self.use_third_marker:
            pts.append(list(self.third_marker))
        return np.asarray(pts, float)


@dataclass
class Scene:
    """The two-robot cell. See docs/scene.md for how each number follows from chapter 4.

    ``L_VT`` is eq. (3.145)'s base-to-base distance; chapter 4 measures its L_VT
    between the shoulders (workspace-sphere centres), which for robots facing
    each other is ``L_VT - 2 a1``.
    """

    L_VT: float = 4.55
    tool_robot_yaw_deg: float = 180.0
    L_CE: float = 0.017
    marker_diameter: float = 0.012
    bolt: list[float] = field(default_factory=lambda: [2.87, 0.0, 0.0])
    bolt_head_height: float = 0.02
    reference_markers: list[list[float]] = field(
        default_factory=lambda: [[2.62, -0.25, 0.006], [3.12, -0.25, 0.006], [2.87, 0.30, 0.006]]
    )
    camera: CameraPlacement = field(default_factory=CameraPlacement)
    tool: ToolConfig = field(default_factory=ToolConfig)

    def __post_init__(self):
        if not self.L_VT > 0:
            raise ConfigError(f"L_VT must be > 0 m; got {self.L_VT}")
        if not self.marker_diameter > 0:
            raise ConfigError(f"marker_diameter must be > 0 m; got {self.marker_diameter}")
        if len(self.reference_markers) != 3:
            raise ConfigError(
                f"reference_markers must list exactly three points R1..R3; got {len(self.reference_markers)}"
            )
        for i, m in enumerate(self.reference_markers):
            _vec3(m, f"reference_markers[{i}]")
        _vec3(self.bolt, "bolt")
        P = self.p_VR
        if np.linalg.matrix_rank(P[1:] - P[0], tol=1e-6) < 2:
            raise ConfigError("reference_markers R1..R3 must not be collinear")

    # -- derived poses -----------------------------------------------------
    @property
    def p_VR(self) -> np.ndarray:
        """Reference markers R1..R3 in V-bar, (3, 3)."""
        return np.asarray(self.reference_markers, float)

    @property
    def X_VT(self) -> np.ndarray:
        """T-bar_T^V: eq. (3.145)'s translation by L_VT along x, then a yaw of the tool robot.

        Eq. (3.145) has no rotation (yaw 0): the tool robot then faces away from
        the workpiece and reaches it with q1 at its +-180 deg limit. The reference
        scene turns it to face the workpiece (yaw 180 deg); see docs/errata.md.
        """
        c, s = np.cos(np.deg2rad(self.tool_robot_yaw_deg)), np.sin(np.deg2rad(self.tool_robot_yaw_deg))
        X = translation([self.L_VT, 0.0, 0.0])
        X[:2, :2] = [[c, -s], [s, c]]
        return X

    @property
    def X_EC(self) -> np.ndarray:
        """Camera frame in the camera robot's ee frame (eq. 3.120)."""
        return translation([0.0, 0.0, self.L_CE])

    @property
    def X_VC_nominal(self) -> np.ndarray:
        """Nominal camera pose (camera frame in V-bar)."""
        return look_at(self.camera.position, self.camera.look_at)

    @property
    def X_VE_camera_nominal(self) -> np.ndarray:
        """Camera robot ee pose that puts the camera at its nominal pose."""
        return self.X_VC_nominal @ np.linalg.inv(self.X_EC)

    def q_V_nominal(self, params=None) -> np.ndarray:
        """q-bar_V: camera-robot joints of the nominal camera pose (Table 3.2 selection)."""

        return inverse_kinematics(self.X_VE_camera_nominal, params=params or IRB4600)

    @property
    def X_TTe_target(self) -> np.ndarray:
        """Tool-robot ee target in T-bar: tool vertical, tip on the bolt head.

        ``tool.target_rotation`` is [n s a] in V-bar (section 7.1.1 gives it in V-bar).
        """
        X_VE = np.eye(4)
        X_VE[:3, :3] = np.asarray(self.tool.target_rotation, float)
        tip = np.asarray(self.bolt, float) + [0.0, 0.0, self.bolt_head_height]
        X_VE[:3, 3] = tip - X_VE[:3, 2] * self.tool.length
        return np.linalg.inv(self.X_VT) @ X_VE

    def q_T_target(self, params=None) -> np.ndarray:
        return inverse_kinematics(self.X_TTe_target, params=params or IRB4600)


def load_scene(path=None) -> Scene:
    """Load a scene YAML (default: ``models/scene.yaml``), validated."""
    return load_yaml(Scene, path or DEFAULT_SCENE_PATH)
