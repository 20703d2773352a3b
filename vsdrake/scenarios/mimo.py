"""MIMO tool-manipulation and camera-adjustment scenarios (sections 7.1, 7.2; Tables 7.1, 7.2).

:class:`ToolRun` and :class:`VisualRun` are the ``tool`` and ``visual`` kinds of the registry: their options
are :class:`~vsdrake.diagrams.tool_system.ToolScenario`'s / :class:`~vsdrake.diagrams.visual_system.VisualScenario`'s
fields plus the feature source and how the start and the scene are given (:data:`ToolOptions`,
:data:`VisualOptions`); each entry's values (Table 7.1's start pose, the printed geometry, ...) are
``catalog.yaml`` defaults. ``run`` simulates, computes :mod:`~vsdrake.scenarios.mimo_metrics` and writes
``metrics.json``, ``timeseries.csv`` and the :mod:`~vsdrake.scenarios.mimo_plots` to ``out``.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import typing
from dataclasses import replace
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError, check_choice
from vsdrake.diagrams.reuse import BuiltSystems
from vsdrake.diagrams.tool_system import ToolScenario, simulate_tool
from vsdrake.diagrams.video import annotate_recording
from vsdrake.diagrams.visual_system import VisualScenario, simulate_visual
from vsdrake.kinematics import JOINT_LIMITS, inverse_kinematics
from vsdrake.maps.mimo import camera_pose
from vsdrake.models.scene import DEFAULT_SCENE_PATH, Scene, load_scene
from vsdrake.scenarios.base import Scenario
from vsdrake.scenarios.mimo_metrics import derived_metrics, tool_metrics, tool_poses, visual_metrics
from vsdrake.scenarios.mimo_plots import plot_tool_run, plot_visual_run
from vsdrake.scenarios.output import save_recording, write_metrics, write_timeseries
from vsdrake.scenarios.registry import get_scenario

__all__ = ["ToolRun", "VisualRun", "ToolOptions", "VisualOptions", "tool_scenario", "visual_scenario", "run"]

FEATURES = ("model", "rendered")

# What the literal chapter-7 scenarios print, for their flags (docs/errata.md X17, K6).
TABLE_7_1_SCENARIO_2_START_DEG = (0.0, 19.16, -22.16, 0.0, 177.01, 0.0)  # q5 outside [-125, 120] deg
TABLE_7_1_FINAL_DEG = (168.69, 26.22, 48.84, 0.0, 16.94, 78.69)
#: Table 7.2: the final camera-robot joints.
TABLE_7_2_FINAL_DEG = {
    "visual-scenario-1-printed": (0.48, 2.21, 2.05, -82.68, 9.46, 77.47),
    "visual-scenario-2-printed": (45.0, 18.59, 4.35, 0.0, 67.06, -45.0),
}


def _options(name: str, base: type, drop: set, extra: list, doc: str) -> type:
    """A dataclass of ``base``'s init fields (minus ``drop``) and ``extra`` ones: a kind's options."""
    hints = typing.get_type_hints(base)
    fields = [
        (f.name, hints[f.name], dataclasses.field(default=f.default, default_factory=f.default_factory))
        for f in dataclasses.fields(base)
        if f.init and f.name not in drop
    ]
    cls = dataclasses.make_dataclass(name, extra + fields)
    cls.__module__, cls.__doc__ = __name__, doc
    return cls


_COMMON = [
    ("features", str, dataclasses.field(default="model")),
    ("scene_file", typing.Optional[str], dataclasses.field(default=None)),
]

#: The tool kind's options (see its docstring).
ToolOptions = _options(
    "ToolOptions",
    ToolScenario,
    {"q_start_deg"},
    _COMMON
    + [
        ("start_offset_deg", typing.Optional[list[float]], dataclasses.field(default=None)),
        ("start_pose", typing.Optional[list[list[float]]], dataclasses.field(default=None)),
        ("start_deg", typing.Optional[list[float]], dataclasses.field(default=None)),
        ("bolt", typing.Optional[list[float]], dataclasses.field(default=None)),
    ],
    """Options of a tool run: :class:`ToolScenario`'s fields, and

    - ``features``: "model" (the analytic maps) or "rendered" (RgbdSensor images, OpenCV);
    - ``scene_file``: a scene YAML in ``models/`` (default ``scene.yaml``), unless ``scene`` is given;
    - the start, one of ``start_offset_deg`` (relative to the target joints), ``start_pose`` (the tool-robot ee
      pose in T-bar, through the IK) or ``start_deg`` (joints);
    - ``bolt``: [x, y, z] (m, V-bar) moves the scene's bolt, and with it the tool target and the rendered bolt.
    """,
)

#: The visual kind's options: VisualScenario's fields and ``features``, ``scene_file``.
VisualOptions = _options(
    "VisualOptions",
    VisualScenario,
    set(),
    list(_COMMON),
    """Options of a camera-adjustment run: :class:`VisualScenario`'s fields, ``features`` and ``scene_file``.""",
)


#: This process's built tool and visual diagrams, reused by ``run(..., reuse=True)`` (a sweep worker's) across runs
#: that differ only in the true plant (vsdrake.diagrams.reuse).
BUILT_SYSTEMS = BuiltSystems()

#: (path, mtime, size) -> Scene: each scene file parsed once per version (a sweep configures every task twice, ~20 ms
#: of YAML each time); callers get a copy.
_SCENES: dict = {}


def _load_scene(path) -> Scene:
    """``load_scene(path)``, the file parsed once while it is unchanged; a deep copy (a Scene is mutable)."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError:
        return load_scene(path)  # its own error
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _SCENES:
        if len(_SCENES) > 16:
            _SCENES.clear()
        _SCENES[key] = load_scene(path)
    return copy.deepcopy(_SCENES[key])


def _scene(options) -> Scene:
    if options.scene is not None:
        return options.scene
    path = Path(DEFAULT_SCENE_PATH)
    return _load_scene(path.with_name(options.scene_file) if options.scene_file else path)


class _MimoRun(Scenario):
    """What the tool and visual kinds share: options -> diagram parameters, run, outputs."""

    exclusive = (("scene", "scene_file"),)
    films = True

    def configure(self, overrides=None):
        options = super().configure(overrides)
        if options.scene is None:  # the scene the run uses, so a sweep's nested scene.* parameters start from it
            options.scene = _scene(options)
        return options

    def validate(self, options) -> None:
        check_choice("features", options.features, FEATURES)
        config = self.diagram_config(options)
        for name, member in inspect.getmembers(type(config)):  # e.g. plant_tool_params checks the length names
            if isinstance(member, property):
                getattr(config, name)

    def judged(self, metrics: dict) -> dict:
        return derived_metrics(metrics)

    def run(self, config=None, *, out=None, meshcat=None, reuse=False):
        """Simulate ``config``; ``reuse``: run a diagram of :data:`BUILT_SYSTEMS`, built once for the runs that differ
        only in the true plant (a sweep worker's; the results are a fresh build's)."""
        systems = BUILT_SYSTEMS if reuse else None
        options = self.configure() if config is None else config
        scenario = self.diagram_config(options)
        dut, series, wall, metrics, plot = self._simulate(scenario, options.features, meshcat, systems)
        metrics.update(scenario=self.name, features=options.features, dissertation_claims=self.dissertation)
        metrics.update(self.provenance(options))
        if self.name.endswith("-printed"):
            _printed_flags(self.name, metrics, dut)
        motion = self._motion(dut, series)
        if meshcat is not None:  # frame the cell, draw the frustum and the path (docs/architecture.md)
            annotate_recording(meshcat, scenario.scene, path_points=self._path(dut, series), plant=dut.plant)
        if out is not None:
            out = Path(out)
            out.mkdir(parents=True, exist_ok=True)
            write_metrics(out, metrics)
            write_timeseries(out, series["t"], {k: v for k, v in series.items() if k != "t"})
            plot(out)
            if meshcat is not None:
                save_recording(out, meshcat)
        result = self.result(options, metrics, series, out)
        result.motion = motion
        return result


class ToolRun(_MimoRun):
    """The ``tool`` kind: Table 7.1's scenarios (section 7.1.1) on :func:`~vsdrake.diagrams.tool_system.build_tool_system`."""

    Config = ToolOptions
    exclusive = (("start_offset_deg", "start_pose", "start_deg"), ("scene", "scene_file"))

    def diagram_config(self, options) -> ToolScenario:
        """The :class:`ToolScenario` of ``options`` (the start through the IK, the bolt moved, ...)."""
        kw = {
            f.name: getattr(options, f.name)
            for f in dataclasses.fields(ToolScenario)
            if f.init and f.name != "q_start_deg"
        }
        scene = _scene(options)
        if options.bolt is not None:
            if options.X_TTe_target is not None:
                raise ConfigError(
                    f"{self.name}: bolt moves the scene's bolt and the tool target with it, but this run's target "
                    "is a fixed X_TTe_target (a printed scenario); give one"
                )
            scene = replace(scene, bolt=options.bolt)  # the Scene validates it
        if options.X_TTe_target is not None:
            kw["X_TTe_target"] = np.asarray(options.X_TTe_target, float)
        if options.start_deg is not None:
            q_start = list(options.start_deg)
        elif options.start_pose is not None:
            q_start = list(np.rad2deg(inverse_kinematics(np.asarray(options.start_pose, float))))
        elif options.start_offset_deg is not None:
            q_start = list(np.rad2deg(scene.q_T_target()) + np.asarray(options.start_offset_deg, float))
        else:
            raise ConfigError(f"{self.name}: give a start: start_offset_deg, start_pose or start_deg")
        kw["scene"] = scene
        return ToolScenario(q_start_deg=q_start, **kw)

    @staticmethod
    def _motion(dut, series) -> dict:
        t, q_T = series["t"], series["tool_robot.state"][:, :6]
        return {"t": t, "q_V": np.tile(dut.q_V, (len(t), 1)), "q_T": q_T}

    @staticmethod
    def _path(dut, series) -> np.ndarray:
        """The tool's end-effector positions (world = V-bar), every 10th sample."""
        return tool_poses(series["tool_robot.state"][::10, :6], dut.scene.X_VT, dut.plant_tool_params)[:, :3, 3]

    def _simulate(self, scenario, features, meshcat, systems=None):
        simulate = simulate_tool if systems is None else systems.simulate_tool
        dut, series, wall = simulate(scenario, meshcat=meshcat, features=features)
        metrics = tool_metrics(dut, series, scenario, wall)
        return dut, series, wall, metrics, lambda d: plot_tool_run(d, series, dut, scenario, self.name)


class VisualRun(_MimoRun):
    """The ``visual`` kind: section 7.2's camera adjustment on :func:`~vsdrake.diagrams.visual_system.build_visual_system`."""

    Config = VisualOptions
    exclusive = (("q_start_deg", "q_start_offset_deg"), ("scene", "scene_file"))

    def diagram_config(self, options) -> VisualScenario:
        kw = {f.name: getattr(options, f.name) for f in dataclasses.fields(VisualScenario) if f.init}
        kw["scene"] = _scene(options)
        return VisualScenario(**kw)

    @staticmethod
    def _motion(dut, series) -> dict:
        t, q_V = series["t"], series["camera_robot.state"][:, :6]
        return {"t": t, "q_V": q_V, "q_T": np.tile(dut.q_T, (len(t), 1))}

    @staticmethod
    def _path(dut, series) -> np.ndarray:
        """The camera centre's positions (world = V-bar), every 10th sample."""
        return np.array([camera_pose(q, dut.visual_model)[:3, 3] for q in series["camera_robot.state"][::10, :6]])

    def _simulate(self, scenario, features, meshcat, systems=None):
        simulate = simulate_visual if systems is None else systems.simulate_visual
        dut, series, wall = simulate(scenario, meshcat=meshcat, features=features)
        metrics = visual_metrics(dut, series, scenario, wall)
        return dut, series, wall, metrics, lambda d: plot_visual_run(d, series, dut, scenario, self.name)


def tool_scenario(name: str, *, duration: float | None = None, **options) -> ToolScenario:
    """The :class:`ToolScenario` of registered tool scenario ``name`` with ``options`` (see :data:`ToolOptions`)."""
    return _diagram_config(name, ToolRun, duration, options)


def visual_scenario(name: str, *, duration: float | None = None, **options) -> VisualScenario:
    """The :class:`VisualScenario` of registered visual scenario ``name`` with ``options``."""
    return _diagram_config(name, VisualRun, duration, options)


def _diagram_config(name, kind, duration, options):
    scenario = get_scenario(name)
    if not isinstance(scenario, kind):
        raise ConfigError(f"{name} is not a {kind.__name__} scenario")
    if duration is not None:
        options["duration"] = duration
    return scenario.diagram_config(scenario.configure(options))


def run(name: str, *, out=None, meshcat=None, **options) -> dict:
    """Run MIMO scenario ``name`` with ``options``; write its outputs to ``out`` (if given); return its metrics."""
    scenario = get_scenario(name)
    if not isinstance(scenario, _MimoRun):
        raise ConfigError(f"{name} is not a MIMO (tool or visual) scenario")
    options = {k: v for k, v in options.items() if not (k == "duration" and v is None)}
    return scenario.run(scenario.configure(options), out=out, meshcat=meshcat).metrics


def _printed_flags(name: str, metrics: dict, dut) -> None:
    """What the literal chapter-7 scenarios get wrong, in metrics['printed'] and metrics['flags']."""

    printed, flags = {}, metrics.setdefault("flags", [])
    if name.startswith("tool-"):
        final = np.asarray(TABLE_7_1_FINAL_DEG)
        q_final = np.rad2deg(dut.q_T_target)
        printed["final_joints_printed_deg"] = final.tolist()
        printed["final_joints_ik_of_printed_pose_deg"] = q_final.tolist()
        printed["final_joints_printed_minus_ik_deg"] = (final - q_final).tolist()
        if name != "tool-scenario-1-printed":
            q_printed = np.deg2rad(TABLE_7_1_SCENARIO_2_START_DEG)
            lo, hi = np.asarray(JOINT_LIMITS).T
            bad = [f"q{j + 1}" for j in range(6) if not lo[j] <= q_printed[j] <= hi[j]]
            printed["start_joints_printed_deg"] = list(TABLE_7_1_SCENARIO_2_START_DEG)
            printed["start_joints_out_of_limits"] = bad
            if bad:
                flags.append("printed_start_joints_out_of_limits")
        if metrics.get("features_out_of_view_s", 0) > 0:
            flags.append("features_out_of_view")
    else:
        printed["final_joints_printed_deg"] = list(TABLE_7_2_FINAL_DEG[name])
        if metrics.get("markers_in_view_fraction", 1.0) == 0.0:
            flags.append("markers_never_in_view")
    metrics["printed"] = printed
