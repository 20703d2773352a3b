"""One built MIMO diagram for every run that differs only in the *true* plant (a sweep worker's reuse).

A robustness study's tasks change the true robot (sections 7.1.2, 7.2.2): ``plant_tool_robot_scale`` /
``plant_camera_robot_scale`` (D-H lengths), ``plant_mass_scale`` and ``plant_rotor_inertia_scale``. In Drake
these are *parameters* of the MultibodyPlant's context, not of its topology: the ``FixedOffsetFrame`` poses the
URDF's joint origins and ``ee`` frame become, the ``RigidBody`` spatial inertias, the ``JointActuator`` rotor
inertias and gear ratios, and the joints' damping. So :class:`BuiltSystems` builds a tool or visual system once
per configuration *without* those fields (nor ``duration``, which only the simulation reads) and, for each run,

- writes the true robots' parameters into the run's new context. The values are read from each true robot
  parsed alone (``add_irb4600`` with the same lengths and :func:`~vsdrake.diagrams.inner_loop.true_plant_options`:
  the same URDF text through the same parser as a fresh build, so bit for bit the same numbers, not a
  re-derivation from the D-H lengths that the URDF's 15 printed digits would round);
- points the true feature map (``CameraAndToolMap`` / ``CameraOnRobotMap`` of the true model; the measured
  features and the view margin) at the run's true model (:func:`~vsdrake.diagrams.tool_system.true_tool_model`,
  :func:`~vsdrake.diagrams.visual_system.true_visual_model`, the fresh build's own functions);
- runs the root diagram with its log sinks built once (:func:`~vsdrake.diagrams.simulation.logged_root`).

Only model features without Meshcat are reused: rendered features and Meshcat draw the links' shapes, which are
geometry, not parameters (the robots have no collision geometry, so the dynamics never see the shapes).
``tests/diagrams/test_reuse.py`` checks every plant parameter and the metrics of reused runs against fresh builds.
"""

from __future__ import annotations

import dataclasses
import json
import threading
from collections import OrderedDict

from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame

from vsdrake.diagrams.inner_loop import true_plant_options
from vsdrake.diagrams.loading import add_irb4600
from vsdrake.diagrams.scene import CAMERA_ROBOT, TOOL_ROBOT
from vsdrake.diagrams.simulation import DEFAULT_LOG_PERIOD, logged_root
from vsdrake.diagrams.tool_system import ToolScenario, build_tool_system, tool_logged_outputs, true_tool_model
from vsdrake.diagrams.tool_system import simulate_tool as fresh_simulate_tool
from vsdrake.diagrams.visual_system import (
    VisualScenario,
    build_visual_system,
    true_visual_model,
    visual_logged_outputs,
)
from vsdrake.diagrams.visual_system import simulate_visual as fresh_simulate_visual
from vsdrake.kinematics import IRB4600
from vsdrake.models.scene import load_scene
from vsdrake.plain import to_plain

__all__ = ["BuiltSystems", "PLANT_FIELDS", "RUN_FIELDS", "plant_parameters", "set_plant_parameters", "structure_key"]

#: The scenario fields that only change the true plant's parameters (and the true feature map).
PLANT_FIELDS = ("plant_tool_robot_scale", "plant_camera_robot_scale", "plant_mass_scale", "plant_rotor_inertia_scale")
#: The scenario fields the simulation reads but the build does not.
RUN_FIELDS = ("duration",)


def structure_key(scenario, features: str) -> str:
    """What a built system depends on: the scenario without :data:`PLANT_FIELDS` and :data:`RUN_FIELDS`."""
    plain = {
        f.name: to_plain(getattr(scenario, f.name), json=True)
        for f in dataclasses.fields(scenario)
        if f.name not in PLANT_FIELDS + RUN_FIELDS
    }
    return json.dumps([type(scenario).__name__, features, plain], sort_keys=True, default=repr)


def plant_parameters(params=IRB4600, mass_scale: float = 1.0, rotor_inertia_scale: float = 1.0) -> list:
    """The context parameters of one true IRB 4600 (D-H lengths ``params``, scaled masses and rotor inertias), as
    (element kind, element name, value): read from the robot parsed alone, as the fresh build parses it."""
    plant = MultibodyPlant(0.0)
    instance = add_irb4600(plant, name="robot", params=params, **true_plant_options(mass_scale, rotor_inertia_scale))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    out = []
    for i in plant.GetFrameIndices(instance):
        frame = plant.get_frame(i)
        if isinstance(frame, FixedOffsetFrame):
            out.append(("frame", frame.name(), frame.GetPoseInParentFrame(context)))
    for i in plant.GetBodyIndices(instance):
        body = plant.get_body(i)
        out.append(("body", body.name(), body.CalcSpatialInertiaInBodyFrame(context)))
    for i in plant.GetJointActuatorIndices(instance):
        actuator = plant.get_joint_actuator(i)
        out.append(("actuator", actuator.name(), (actuator.rotor_inertia(context), actuator.gear_ratio(context))))
    for i in plant.GetJointIndices(instance):
        joint = plant.get_joint(i)
        if joint.num_velocities() > 0:
            out.append(("joint", joint.name(), joint.GetDampingVector(context)))
    return out


def set_plant_parameters(plant, context, instance_name: str, parameters: list) -> None:
    """Write :func:`plant_parameters` into ``plant``'s ``context`` for model instance ``instance_name``."""
    instance = plant.GetModelInstanceByName(instance_name)
    for kind, name, value in parameters:
        if kind == "frame":
            plant.GetFrameByName(name, instance).SetPoseInParentFrame(context, value)
        elif kind == "body":
            plant.GetBodyByName(name, instance).SetSpatialInertiaInBodyFrame(context, value)
        elif kind == "actuator":
            actuator = plant.GetJointActuatorByName(name, instance)
            actuator.SetRotorInertia(context, value[0])
            actuator.SetGearRatio(context, value[1])
        else:
            plant.GetJointByName(name, instance).SetDampingVector(context, value)


def _subsystems(diagram):
    for system in diagram.GetSystems():
        yield system
        if hasattr(system, "GetSystems"):
            yield from _subsystems(system)


@dataclasses.dataclass
class _Entry:
    system: object  # the built ToolSystem / VisualSystem
    root: object  # its LoggedRoot
    true_maps: list  # the feature maps that hold the true model


class BuiltSystems:
    """Built tool and visual systems of one process, reused across runs that differ only in :data:`PLANT_FIELDS`.

    ``simulate_tool`` / ``simulate_visual`` take and return what :func:`~vsdrake.diagrams.tool_system.simulate_tool`
    / :func:`~vsdrake.diagrams.visual_system.simulate_visual` do (with their default log period and accuracy); a run
    that cannot reuse (rendered features, Meshcat, a run while another thread's runs) is a fresh build. At most ``max_systems`` built systems are
    kept (least recently used first out). ``builds`` / ``reuses`` count what happened.
    """

    def __init__(self, max_systems: int = 4):
        self.max_systems = int(max_systems)
        self._systems: OrderedDict[str, _Entry] = OrderedDict()
        self._parameters: dict[str, list] = {}
        self.builds = 0
        self.reuses = 0
        # a run points the built system's true map at its own model: one run at a time (a worker with several
        # threads builds afresh for the others)
        self._lock = threading.Lock()

    def clear(self) -> None:
        self._systems.clear()
        self._parameters.clear()

    def _robot_parameters(self, params, mass_scale, rotor_inertia_scale) -> list:
        key = json.dumps([to_plain(params, json=True), mass_scale, rotor_inertia_scale], default=repr)
        if key not in self._parameters:
            if len(self._parameters) > 64:
                self._parameters.clear()
            self._parameters[key] = plant_parameters(params, mass_scale, rotor_inertia_scale)
        return self._parameters[key]

    def _entry(self, key, build, name, logged_outputs, true_model) -> _Entry:
        entry = self._systems.get(key)
        if entry is not None:
            self._systems.move_to_end(key)
            self.reuses += 1
            return entry
        system = build()
        old = getattr(system, true_model)
        maps = [s for s in _subsystems(system.diagram) if getattr(s, "_model", None) is old]
        # the same outputs simulate_tool / simulate_visual log for this system (peak_voltage with limits)
        entry = _Entry(system, logged_root(system.diagram, name, logged_outputs(system), DEFAULT_LOG_PERIOD), maps)
        self._systems[key] = entry
        while len(self._systems) > self.max_systems:
            self._systems.popitem(last=False)
        self.builds += 1
        return entry

    def _prepare(self, system, scenario, camera_params, tool_params):
        """A ``prepare(root_context)``: both robots' true parameters into the plant's context."""
        mass, rotor = scenario.plant_mass_scale, scenario.plant_rotor_inertia_scale
        robots = (
            (CAMERA_ROBOT, self._robot_parameters(camera_params, mass, rotor)),
            (TOOL_ROBOT, self._robot_parameters(tool_params, mass, rotor)),
        )

        def prepare(context):
            plant_context = system.plant.GetMyMutableContextFromRoot(context)
            for name, parameters in robots:
                set_plant_parameters(system.plant, plant_context, name, parameters)

        return prepare

    def _reusing(self, fresh, reuse, scenario, features, meshcat):
        """``reuse(scenario, features)`` on a built system, or ``fresh(...)`` where a built one cannot serve
        (other features, a Meshcat recording, or the built systems busy in another thread)."""
        if features != "model" or meshcat is not None or not self._lock.acquire(blocking=False):
            return fresh(scenario, meshcat=meshcat, features=features)
        try:
            return reuse(scenario, features)
        finally:
            self._lock.release()

    def simulate_tool(self, scenario: ToolScenario, *, features: str = "model", meshcat=None):
        """:func:`~vsdrake.diagrams.tool_system.simulate_tool`, reusing a built system when it can."""
        return self._reusing(fresh_simulate_tool, self._simulate_tool, scenario, features, meshcat)

    def _simulate_tool(self, scenario, features):
        entry = self._entry(
            structure_key(scenario, features),
            lambda: build_tool_system(scenario, features=features),
            "tool_system",
            tool_logged_outputs,
            "true_tool_model",
        )
        built = entry.system
        true_model = true_tool_model(scenario, built.scene, built.q_V)
        for system in entry.true_maps:
            system._model = true_model
        system = dataclasses.replace(built, true_tool_model=true_model, plant_tool_params=scenario.plant_tool_params)
        return fresh_simulate_tool(
            scenario,
            features=features,
            system=system,
            root=entry.root,
            prepare=self._prepare(system, scenario, IRB4600, scenario.plant_tool_params),
        )

    def simulate_visual(self, scenario: VisualScenario, *, features: str = "model", meshcat=None):
        """:func:`~vsdrake.diagrams.visual_system.simulate_visual`, reusing a built system when it can."""
        return self._reusing(fresh_simulate_visual, self._simulate_visual, scenario, features, meshcat)

    def _simulate_visual(self, scenario, features):
        entry = self._entry(
            structure_key(scenario, features),
            lambda: build_visual_system(scenario, features=features),
            "visual_system",
            visual_logged_outputs,
            "true_visual_model",
        )
        built = entry.system
        scene = scenario.scene or load_scene()  # as build_visual_system
        true_model = true_visual_model(scenario, scene, built.q_V_start, built.q_V_target)
        for system in entry.true_maps:
            system._model = true_model
        system = dataclasses.replace(
            built, true_visual_model=true_model, plant_camera_params=scenario.plant_camera_params
        )
        return fresh_simulate_visual(
            scenario,
            features=features,
            system=system,
            root=entry.root,
            prepare=self._prepare(system, scenario, scenario.plant_camera_params, IRB4600),
        )
