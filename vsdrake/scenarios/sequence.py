"""The ``full-sequence`` scenario: the three stages of Figs. 2.2-2.3 in one run (issue 6, item 7).

stage 1, search (chapter 4)
    :func:`~vsdrake.scenarios.search.locate_camera`'s search, by default on the simulated robot
    (``search_driver="diagram"``). It hands over the found node: camera centre ``p_VC``, joints
    ``q_V`` (the node's IK solution), pictures needed ``N`` and the field's noise ``sigma`` there.
stage 2, camera adjustment (section 2.4, Fig. 2.4; chapter 6.2)
    The visual system (:func:`~vsdrake.diagrams.visual_system.simulate_visual`) starts at the
    found joints ``q_V``. At the found node the camera looks straight down (section 4.3.3's
    search orientation), so reference marker R2 is out of view. The target keeps the found
    centre ``p_VC`` and re-aims the camera with the construction of q-bar_V
    (:func:`~vsdrake.models.scene.look_at` towards the scene's ``camera.look_at``, next to
    the bolt), converted to joints by the analytic IK nearest the found joints
    (:func:`camera_adjustment_target`). The start may have R1..R3 out of view
    (``require_start_in_view=False``): the feedforward moves the camera, the feedback holds
    until all three markers are seen. With ``features="rendered"`` each lens's image gets the
    found node's noise ``sigma`` and the camera delivers one average of
    ``min(N, max_average_frames)`` frames (eqs. 1.4-1.5).
stage 3, tool manipulation (section 2.5; chapter 6.1)
    ``tool-scenario-1`` (:func:`~vsdrake.scenarios.mimo.tool_scenario`) with the camera robot
    held at stage 2's final (simulated) camera joints. During stages 1 and 2 the tool robot holds
    stage 3's start pose, so the cell does not jump between stages.

Outputs: ``OUT/stage1_search/``, ``OUT/stage2_camera_adjustment/`` and ``OUT/stage3_tool/``
(``metrics.json``; stages 2-3 also ``timeseries.csv`` and plots), a summary ``OUT/metrics.json``
(found node and pose, the joints handed over at each stage, per-stage checks and wall times)
and one Meshcat recording ``OUT/recording.html``.

Status and checks. A stage is ``completed`` or ``failed``. It fails if it raises, or if it
cannot hand over: stage 2 must end stable with R1..R3 detected in its final frame, and the
re-aimed camera must be able to see the tool target (checked before stage 2 runs; stage 3's
builder checks it again at the final joints). A failed stage writes its ``metrics.json`` with
``status: failed``, the error and what it had measured; the later stages are not run, the summary
says which stage failed, and :func:`run` raises :class:`SequenceError` after writing it. A
completed stage also carries ``checks``: its numbers next to the dissertation's claims (stage 2:
section 7.2's 0.5 px; stage 3: tool-scenario-1's settling < 0.3 s, 1 mm, 0.1 deg), each with a
verdict. A missed claim is reported (``passed: false``), not an error: the hand-over is valid.

The recording. A ``MeshcatVisualizer`` records each frame at its context's time, so three
simulations that each start at t = 0 would overwrite one another's frames; and
``Meshcat.StartRecording`` discards the frames recorded so far (pydrake 1.51.1, checked), so the
stages cannot each open their own session either. :func:`run` opens one recording session.
Stage 1 (diagram driver) records live through its own ``MeshcatVisualizer`` on [0, T1]. Stages
2 and 3 are simulated without Meshcat, exactly as their stand-alone runners do, and their logged
joint trajectories are replayed afterwards into the same animation at [T1, T1 + T2] and
[T1 + T2, T1 + T2 + T3] through a :func:`~vsdrake.diagrams.scene.build_scene` visualizer (same
geometry paths) at 64 frames/s. The robot a stage holds (the tool robot in stage 2, the camera
robot in stage 3) is drawn at its held reference, where it starts at rest. With the library
search driver no robot moves in stage 1 and the recording starts at stage 2.
"""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError
from vsdrake.diagrams.scene import build_scene
from vsdrake.diagrams.tool_system import simulate_tool
from vsdrake.diagrams.visual_system import VisualScenario, simulate_visual
from vsdrake.errors import VsdrakeError
from vsdrake.maps.mimo import ToolModel, tool_points_in_camera
from vsdrake.models.scene import load_scene
from vsdrake.scenarios.base import Scenario
from vsdrake.scenarios.mimo import plot_tool_run, tool_scenario
from vsdrake.scenarios.output import json_safe, write_metrics, write_timeseries
from vsdrake.scenarios.registry import get_scenario, scenarios_of
from vsdrake.scenarios.sequence_stages import (
    RECORDING_FPS,
    HandOverError,
    averaging_frames,
    camera_adjustment_target,
    locate_stage1,
    plot_stage2,
    replay,
    stage1_metrics,
    stage2_metrics,
    stage3_metrics,
)

__all__ = ["STAGES", "HandOverError", "SequenceConfig", "SequenceError", "SequenceRun", "run"]

#: Output sub-directory of each stage, in order.
STAGES = ("stage1_search", "stage2_camera_adjustment", "stage3_tool")

FEATURES = ("model", "rendered")
SEARCH_MODES = ("fast", "rendered")
SEARCH_DRIVERS = ("library", "diagram")

_DEFAULT_STAGE_DURATION_S = 2.0


class SequenceError(VsdrakeError, ValueError):
    """A stage failed; raised by :meth:`SequenceRun.run` after every output (and the summary) is written.

    ``metrics`` holds the summary that ``OUT/metrics.json`` has.
    """

    def __init__(self, message: str, metrics: dict):
        super().__init__(message)
        self.metrics = metrics


def _check_choice(name, value, valid):
    if value not in valid:
        raise ConfigError(f"{name} must be one of {list(valid)}; got {value!r}")


@dataclass
class SequenceConfig:
    """Options of ``full-sequence``.

    Attributes
    ----------
    duration : float, optional
        Simulated time of stages 2 and 3 each (s); shorthand for both ``stage2_duration`` and
        ``stage3_duration`` (default 2 s each).
    features : {"rendered", "model"}
        Image features of stages 2 and 3: rendered ZED 2 images (1920 x 1080, 30 fps, pixel-area
        integrated marker windows; stage 2 with the found node's noise and a running average of up
        to N frames while the camera is still) or the analytic maps (a quick run).
    seed : int
        Search field and tie-break seed (stage 1).
    search_mode : {"fast", "rendered"}
        Where stage 1's N comes from (the NoiseField, or rendered images and Algorithm 1).
    search_driver : {"diagram", "library"}
        Stage 1 on the simulated robot (recorded) or the pure search loop (no robot moves).
    resolution : float
        Stage 1's grid spacing (m); 0.05 is a coarse, fast grid.
    field : {"dissertation", "two_minima", "random"}
        Stage 1's noise field.
    max_average_frames : int
        Cap on stage 2's frames per averaged image (N = min(stage 1's N, cap)). With the running
        average the measurement rate stays the camera's; the cap bounds the average's memory.
        Both N and the cap are reported.
    stage2_duration, stage3_duration : float, optional
        Simulated time of each stage (s).
    look_at : (3,), optional
        Where stage 2 aims the camera (default the scene's ``camera.look_at``).
    record : bool
        Write ``out/recording.html``.
    plots : bool
        Write the stage 2-3 plots.
    max_search_time : float
        Simulated-time limit of stage 1's diagram driver (s).

    """

    duration: float | None = None
    features: str = "rendered"
    seed: int = 0
    search_mode: str = "fast"
    search_driver: str = "diagram"
    resolution: float = 0.025
    field: str = "dissertation"
    max_average_frames: int = 16
    stage2_duration: float | None = None
    stage3_duration: float | None = None
    look_at: list[float] | None = None
    record: bool = True
    plots: bool = True
    max_search_time: float = 120.0

    def __post_init__(self):
        _check_choice("features", self.features, FEATURES)
        _check_choice("search_mode", self.search_mode, SEARCH_MODES)
        _check_choice("search_driver", self.search_driver, SEARCH_DRIVERS)
        _check_choice("field", self.field, ("dissertation", "two_minima", "random"))
        averaging_frames(1, self.max_average_frames)  # validates the cap
        self.durations  # validates them

    @property
    def durations(self) -> dict:
        """{stage2_duration, stage3_duration} (s), ``duration`` standing for both."""
        durations = {}
        for key in ("stage2_duration", "stage3_duration"):
            value, duration = getattr(self, key), self.duration
            if duration is not None and value is not None and value != duration:
                raise ConfigError(f"conflicting options: duration={duration} and {key}={value}; give one")
            v = value if value is not None else (duration if duration is not None else _DEFAULT_STAGE_DURATION_S)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and v > 0):
                raise ConfigError(f"{key} must be a number of seconds > 0; got {v!r}")
            durations[key] = float(v)
        return durations


class SequenceRun(Scenario):
    """The ``sequence`` kind: the three stages of Figs. 2.2-2.3 end to end (its claims: each stage's checks)."""

    Config = SequenceConfig

    def judge(self, metrics: dict, overrides: dict | None = None) -> list[dict]:
        """Each stage's own checks (they hold for any options)."""
        return [
            {
                "claim": f"stages.{stage}.{name}",
                "text": c.get("claim", ""),
                "value": c.get("value"),
                "passed": bool(c.get("passed")),
            }
            for stage, sm in metrics.get("stages", {}).items()
            for name, c in (sm.get("checks") or {}).items()
        ]

    def run(self, config=None, *, out=None, meshcat=None):
        config = self.configure() if config is None else config
        if out is not None:
            summary, series = _run_stages(self.name, config, Path(out), meshcat)
        else:  # the stages write as they go: into a directory that is dropped
            with tempfile.TemporaryDirectory(prefix="vsdrake-sequence-") as tmp:
                summary, series = _run_stages(self.name, config, Path(tmp), meshcat)
        return self.result(config, summary, series, out)


def run(name: str = "full-sequence", *, out=None, meshcat=None, **options) -> dict:
    """Run ``full-sequence`` with ``options`` (:class:`SequenceConfig` fields) into ``out``; return the summary.

    Raises ConfigError for a bad option (before anything runs), SequenceError when a stage failed (its
    metrics.json has the error and the summary is written first).
    """
    scenario = get_scenario(name)
    if not isinstance(scenario, SequenceRun):
        raise ConfigError(f"{name} is not a sequence scenario; valid names: {sorted(scenarios_of(SequenceRun))}")
    options = {k: v for k, v in options.items() if not (k == "duration" and v is None)}
    return scenario.run(scenario.configure(options), out=out, meshcat=meshcat).metrics


def _run_stages(name: str, config: SequenceConfig, out: Path, meshcat):
    """The three stages into ``out``: (summary, {stage: series})."""
    c = config
    features, seed, search_mode, search_driver = c.features, c.seed, c.search_mode, c.search_driver
    resolution, field, max_average_frames, look_at = c.resolution, c.field, c.max_average_frames, c.look_at
    record, plots, max_search_time, durations = c.record, c.plots, c.max_search_time, c.durations
    stream = sys.stdout
    scene = load_scene()
    look_at = np.asarray(scene.camera.look_at if look_at is None else look_at, float)
    if record and meshcat is None:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
    if not record:
        meshcat = None
    if meshcat is not None:
        meshcat.Delete()
        meshcat.DeleteRecording()
        # One recording session for all stages: StartRecording discards the frames recorded so far.
        meshcat.StartRecording(frames_per_second=RECORDING_FPS)

    wall0 = time.perf_counter()
    summary = {
        "scenario": name,
        "features": features,
        "search_mode": search_mode,
        "search_driver": search_driver,
        "seed": seed,
        "grid_resolution_m": resolution,
        "field": field,
        "durations_s": durations,
        "stages": {s: {"status": "not_run"} for s in STAGES},
        "completed": False,
        "passed": False,
        "failed_stage": None,
        "error": None,
    }
    segments = []  # (stage, t_offset, t, q_V, q_T) for the recording
    t_offset = 0.0

    def stage(key, label, body):
        """Run ``body() -> metrics``; record status, wall time and checks; False if it failed."""
        sub = out / key
        t0 = time.perf_counter()
        try:
            m = body(sub)
        except Exception as exc:  # noqa: BLE001 - a failed stage is written, and the sequence stops
            err = f"{type(exc).__name__}: {exc}"
            wall = time.perf_counter() - t0
            partial = state.get("partial", {}).get(key, {})  # what the stage measured before it failed
            write_metrics(sub, {**partial, "stage": label, "status": "failed", "error": err, "stage_wall_time_s": wall})
            summary["stages"][key] = {"status": "failed", "error": err, "wall_time_s": wall, "out": str(sub)}
            summary.update(failed_stage=key, error=err)
            print(f"{key}: FAILED ({err})", file=stream, flush=True)
            return False
        wall = time.perf_counter() - t0
        m["status"] = "completed"
        m["stage_wall_time_s"] = wall
        write_metrics(sub, m)
        checks = m.get("checks", {})
        summary["stages"][key] = {
            "status": "completed",
            "passed": all(c["passed"] for c in checks.values()),
            "checks": checks,
            "wall_time_s": wall,
            "out": str(sub),
        }
        print(
            f"{key}: "
            + ", ".join(
                f"{k}={c['value']:.4g}{'' if c['passed'] else ' (NOT ' + c['claim'] + ')'}"
                if isinstance(c["value"], float)
                else f"{k}={c['value']}"
                for k, c in checks.items()
            )
            + f" [{wall:.1f} s wall]",
            file=stream,
            flush=True,
        )
        return True

    stage3 = tool_scenario("tool-scenario-1", scene=scene, duration=durations["stage3_duration"])
    q_T_start = np.deg2rad(np.asarray(stage3.q_start_deg, float))
    state = {}

    # -- stage 1 ------------------------------------------------------------------------------------
    def stage1(sub):
        loc = locate_stage1(
            scene,
            meshcat if search_driver == "diagram" else None,
            mode=search_mode,
            driver=search_driver,
            seed=seed,
            resolution=resolution,
            field=field,
            q_tool=q_T_start,
            max_time=max_search_time,
        )
        state["loc"] = loc
        m = stage1_metrics(loc, mode=search_mode, driver=search_driver, seed=seed, resolution=resolution, field=field)
        m["q_T_held_deg"] = np.rad2deg(q_T_start).tolist()
        return m

    ok = stage("stage1_search", "search", stage1)
    loc = state.get("loc")
    if loc is not None:
        summary["found"] = {
            "node": loc.node,
            "p_VC_m": loc.p_VC.tolist(),
            "q_V_rad": loc.q_V.tolist(),
            "q_V_deg": np.rad2deg(loc.q_V).tolist(),
            "pictures_needed": loc.pictures_needed,
            "sigma": loc.sigma,
            "reached_global_minimum": loc.reached_global_minimum,
        }
        if loc.diagram_run is not None and meshcat is not None:
            t_offset = float(loc.diagram_run.sim_time)
            segments.append(("stage1_search", 0.0, t_offset))

    # -- stage 2 ------------------------------------------------------------------------------------
    def stage2(sub):
        X_VC, q_target = camera_adjustment_target(loc.p_VC, loc.q_V, scene, look_at=look_at)
        tool_model = ToolModel.from_scene(scene, q_V=q_target)  # fail now rather than after stage 2
        if not np.all(tool_model.camera.visible(tool_points_in_camera(scene.q_T_target(), tool_model))):
            raise HandOverError(
                "the tool target would not be in view of the re-aimed camera at "
                f"{np.round(loc.p_VC, 4).tolist()} m; stage 3 could not run"
            )
        n_used = averaging_frames(loc.pictures_needed, max_average_frames)
        noise = dict(image_noise_sigma=loc.sigma, average_frames=n_used) if features == "rendered" else {}
        scenario = VisualScenario(
            q_start_deg=np.rad2deg(loc.q_V).tolist(),
            q_target_deg=np.rad2deg(q_target).tolist(),
            require_start_in_view=False,
            q_T_deg=np.rad2deg(q_T_start).tolist(),
            duration=durations["stage2_duration"],
            scene=scene,
            **noise,
        )
        dut, series, wall = simulate_visual(scenario, features=features)
        m = stage2_metrics(
            dut,
            series,
            scenario,
            wall,
            loc=loc,
            q_target=q_target,
            X_VC=X_VC,
            look_at=look_at,
            n_used=n_used,
            cap=int(max_average_frames),
            features=features,
        )
        write_timeseries(sub, series["t"], {k: v for k, v in series.items() if k != "t"})
        if plots:
            plot_stage2(sub, series, scenario, q_target)
        q_final = series["camera_robot.state"][-1, :6]
        state.setdefault("partial", {})["stage2_camera_adjustment"] = m
        if not (m["stable"] and np.all(np.isfinite(q_final)) and m["checks"]["markers_seen_at_end"]["passed"]):
            raise HandOverError(
                f"stage 2 ended without a camera pose to hand over (stable: {m['stable']}, markers "
                f"valid in the final frame: {m['markers_valid_final']})"
            )
        state["q_V_final"] = q_final.copy()
        state["stage2_series"] = series
        state["q_T_held"] = dut.q_T.copy()
        summary["handover"] = {"stage2": m["handover"]}
        summary["averaging"] = m["averaging"]
        return m

    if ok:
        ok = stage("stage2_camera_adjustment", "camera adjustment", stage2)
        if "stage2_series" in state and meshcat is not None:
            s = state["stage2_series"]
            segments.append(("stage2_camera_adjustment", t_offset, t_offset + s["t"][-1]))
            state["replay2"] = (
                t_offset,
                s["t"],
                s["camera_robot.state"][:, :6],
                np.tile(state["q_T_held"], (len(s["t"]), 1)),
            )
            t_offset += float(s["t"][-1])

    # -- stage 3 ------------------------------------------------------------------------------------
    def stage3_body(sub):
        q_V = state["q_V_final"]
        scenario = tool_scenario(
            "tool-scenario-1", scene=scene, duration=durations["stage3_duration"], q_V_deg=np.rad2deg(q_V).tolist()
        )
        dut, series, wall = simulate_tool(scenario, features=features)
        m = stage3_metrics(dut, series, scenario, wall, q_V=q_V, features=features)
        write_timeseries(sub, series["t"], {k: v for k, v in series.items() if k != "t"})
        if plots:
            plot_tool_run(sub, series, dut, scenario, "full-sequence stage 3")
        state["stage3_series"] = series
        summary["handover"]["stage3"] = m["handover"]
        return m

    if ok:
        ok = stage("stage3_tool", "tool manipulation", stage3_body)
        if "stage3_series" in state and meshcat is not None:
            s = state["stage3_series"]
            segments.append(("stage3_tool", t_offset, t_offset + s["t"][-1]))
            state["replay3"] = (
                t_offset,
                s["t"],
                np.tile(state["q_V_final"], (len(s["t"]), 1)),
                s["tool_robot.state"][:, :6],
            )

    # -- recording and summary ---------------------------------------------------------------------
    if meshcat is not None:
        t0 = time.perf_counter()
        replays = [state[k] for k in ("replay2", "replay3") if k in state]
        if replays:
            scene_diagram = build_scene(scene, meshcat)
            for args in replays:
                replay(meshcat, scene_diagram, *args)
        meshcat.StopRecording()
        meshcat.PublishRecording()
        out.mkdir(parents=True, exist_ok=True)
        (out / "recording.html").write_text(meshcat.StaticHtml())
        summary["recording"] = {
            "path": str(out / "recording.html"),
            "frames_per_second": RECORDING_FPS,
            "stage_time_offsets_s": {k: [a, b] for k, a, b in segments},
            "how": "stage 1 live (diagram driver), stages 2-3 replayed from their logged joint trajectories",
            "wall_time_s": time.perf_counter() - t0,
        }
    summary["completed"] = all(summary["stages"][s]["status"] == "completed" for s in STAGES)
    summary["passed"] = summary["completed"] and all(summary["stages"][s]["passed"] for s in STAGES)
    summary["wall_time_s"] = time.perf_counter() - wall0
    write_metrics(out, summary)
    summary = json_safe(summary)
    print(
        f"full-sequence: completed={summary['completed']}, all checks passed={summary['passed']}, "
        f"{summary['wall_time_s']:.1f} s wall; wrote {out}/metrics.json",
        file=stream,
        flush=True,
    )
    if not summary["completed"]:
        raise SequenceError(
            f"full-sequence stopped at {summary['failed_stage']}: {summary['error']} (outputs in {out})", summary
        )
    series = {k: state[f"{k[:6]}_series"] for k in STAGES if f"{k[:6]}_series" in state}
    return summary, series
