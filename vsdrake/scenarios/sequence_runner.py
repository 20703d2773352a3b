"""The three stages of ``full-sequence`` run one after another, each handing over to the next (Figs. 2.2-2.3).

:class:`StageRunner` holds what the stages share (the scene, the output directory, the one Meshcat recording
session, the summary) and runs stage 1 (:meth:`stage1`), 2 (:meth:`stage2`) and 3 (:meth:`stage3`) through
:meth:`stage`, which writes each stage's ``metrics.json`` (also when it fails) and stops the sequence at a
failure. See :mod:`vsdrake.scenarios.sequence` for what each stage does and how the recording works.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from vsdrake.diagrams.scene import build_scene
from vsdrake.diagrams.tool_system import simulate_tool
from vsdrake.diagrams.visual_system import VisualScenario, simulate_visual
from vsdrake.maps.mimo import ToolModel, tool_points_in_camera
from vsdrake.models.limits import resolve_limits
from vsdrake.models.scene import load_scene
from vsdrake.scenarios.mimo import tool_scenario
from vsdrake.scenarios.mimo_metrics import LIMIT_KEYS
from vsdrake.scenarios.mimo_plots import plot_tool_run
from vsdrake.scenarios.output import json_safe, save_figures, save_recording, write_metrics, write_timeseries
from vsdrake.scenarios.search import search_figures
from vsdrake.scenarios.sequence_metrics import plot_stage2, stage1_metrics, stage2_metrics, stage3_metrics
from vsdrake.scenarios.sequence_stages import (
    RECORDING_FPS,
    STAGES,
    HandOverError,
    SequenceError,
    averaging_frames,
    camera_adjustment_target,
    locate_stage1,
    replay,
)
from vsdrake.search.algorithm import FieldEnvironment

__all__ = ["StageRunner"]


class StageRunner:
    """One ``full-sequence`` run of ``config`` (a :class:`~vsdrake.scenarios.sequence.SequenceConfig`) into ``out``."""

    def __init__(self, name: str, config, out: Path, meshcat=None, *, provenance: dict | None = None):
        self.name, self.config, self.out = name, config, Path(out)
        self.provenance = dict(provenance or {})  # reconstruction flags (Scenario.provenance)
        self.durations = config.durations
        self.scene = load_scene()
        self.look_at = np.asarray(self.scene.camera.look_at if config.look_at is None else config.look_at, float)
        if config.record and meshcat is None:
            from pydrake.geometry import Meshcat

            meshcat = Meshcat()
        self.meshcat = meshcat if config.record else None
        stage3 = tool_scenario("tool-scenario-1", scene=self.scene, duration=self.durations["stage3_duration"])
        self.q_T_start = np.deg2rad(np.asarray(stage3.q_start_deg, float))  # the tool robot holds stage 3's start
        self.state = {}  # what a stage hands over: loc, q_V_final, q_T_held, series, partial metrics
        self.segments = []  # (stage, t_start, t_end) of the recording
        self.replays = []  # (t_offset, t, q_V, q_T) of stages 2-3
        self.motion_segments = []  # the same, with or without Meshcat (Result.motion, --video)
        self.t_offset = 0.0
        c = config
        self.summary = {
            "scenario": name,
            "features": c.features,
            "search_mode": c.search_mode,
            "search_driver": c.search_driver,
            "seed": c.seed,
            "limits": resolve_limits(c.limits).name if resolve_limits(c.limits) is not None else "ideal",
            "grid_resolution_m": c.resolution,
            "field": c.field,
            "durations_s": self.durations,
            "stages": {s: {"status": "not_run"} for s in STAGES},
            "completed": False,
            "passed": False,
            "failed_stage": None,
            "error": None,
            **self.provenance,
        }

    def run(self) -> tuple[dict, dict]:
        """All three stages, the recording and the summary: (summary, {stage: series})."""
        if self.meshcat is not None:
            self.meshcat.Delete()
            self.meshcat.DeleteRecording()
            # One recording session for all stages: StartRecording discards the frames recorded so far.
            self.meshcat.StartRecording(frames_per_second=RECORDING_FPS)
        wall0 = time.perf_counter()
        ok = self.stage("stage1_search", "search", self.stage1)
        self._after_stage1()
        if ok:
            ok = self.stage("stage2_camera_adjustment", "camera adjustment", self.stage2)
            self._segment("stage2_camera_adjustment", "camera_robot.state")
        if ok:
            self.stage("stage3_tool", "tool manipulation", self.stage3)
            self._segment("stage3_tool", "tool_robot.state")
        if self.meshcat is not None:
            self._record()
        summary = self.summary
        summary["completed"] = all(summary["stages"][s]["status"] == "completed" for s in STAGES)
        summary["passed"] = summary["completed"] and all(summary["stages"][s]["passed"] for s in STAGES)
        summary["wall_time_s"] = time.perf_counter() - wall0
        write_metrics(self.out, summary)
        summary = json_safe(summary)
        print(
            f"full-sequence: completed={summary['completed']}, all checks passed={summary['passed']}, "
            f"{summary['wall_time_s']:.1f} s wall; wrote {self.out}/metrics.json",
            file=sys.stdout,
            flush=True,
        )
        if not summary["completed"]:
            raise SequenceError(
                f"full-sequence stopped at {summary['failed_stage']}: {summary['error']} (outputs in {self.out})",
                summary,
            )
        return summary, {k: self.state[f"{k}/series"] for k in STAGES if f"{k}/series" in self.state}

    def stage(self, key: str, label: str, body) -> bool:
        """Run ``body(sub) -> metrics``; record status, wall time and checks; False if it failed."""
        sub, summary = self.out / key, self.summary
        t0 = time.perf_counter()
        try:
            m = body(sub)
        except Exception as exc:  # noqa: BLE001 - a failed stage is written, and the sequence stops
            err = f"{type(exc).__name__}: {exc}"
            wall = time.perf_counter() - t0
            partial = self.state.get(f"{key}/partial", {})  # what the stage measured before it failed
            write_metrics(sub, {**partial, "stage": label, "status": "failed", "error": err, "stage_wall_time_s": wall})
            summary["stages"][key] = {"status": "failed", "error": err, "wall_time_s": wall, "out": str(sub)}
            summary.update(failed_stage=key, error=err)
            print(f"{key}: FAILED ({err})", file=sys.stdout, flush=True)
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
        if "time_to_1mm_s" in m:  # stages 2-3: the limits study's numbers (docs/limits.md)
            summary["stages"][key]["limits_study"] = {k: m[k] for k in LIMIT_KEYS if k in m}
        shown = ", ".join(
            f"{k}={c['value']:.4g}{'' if c['passed'] else ' (NOT ' + c['claim'] + ')'}"
            if isinstance(c["value"], float)
            else f"{k}={c['value']}"
            for k, c in checks.items()
        )
        print(f"{key}: {shown} [{wall:.1f} s wall]", file=sys.stdout, flush=True)
        return True

    # -- stage 1: search -----------------------------------------------------------------------------
    def stage1(self, sub) -> dict:
        c = self.config
        loc = locate_stage1(
            self.scene,
            self.meshcat if c.search_driver == "diagram" else None,
            mode=c.search_mode,
            driver=c.search_driver,
            seed=c.seed,
            resolution=c.resolution,
            field=c.field,
            q_tool=self.q_T_start,
            max_time=c.max_search_time,
            limits=c.limits,
        )
        self.state["loc"] = loc
        m = stage1_metrics(
            loc, mode=c.search_mode, driver=c.search_driver, seed=c.seed, resolution=c.resolution, field=c.field
        )
        m["q_T_held_deg"] = np.rad2deg(self.q_T_start).tolist()
        if c.plots:
            problem = loc.problem
            N = FieldEnvironment(problem.nodes, problem.field, problem.sigma_target).N
            save_figures(sub, search_figures(problem, loc.result, N, title="full-sequence stage 1"))
        return m

    def _after_stage1(self) -> None:
        loc = self.state.get("loc")
        if loc is None:
            return
        self.summary["found"] = {
            "node": loc.node,
            "p_VC_m": loc.p_VC.tolist(),
            "q_V_rad": loc.q_V.tolist(),
            "q_V_deg": np.rad2deg(loc.q_V).tolist(),
            "pictures_needed": loc.pictures_needed,
            "sigma": loc.sigma,
            "reached_global_minimum": loc.reached_global_minimum,
        }
        if loc.diagram_run is not None and self.meshcat is not None:
            self.t_offset = float(loc.diagram_run.sim_time)
            self.segments.append(("stage1_search", 0.0, self.t_offset))

    # -- stage 2: camera adjustment ------------------------------------------------------------------
    def stage2(self, sub) -> dict:
        c, scene, loc = self.config, self.scene, self.state["loc"]
        X_VC, q_target = camera_adjustment_target(loc.p_VC, loc.q_V, scene, look_at=self.look_at)
        tool_model = ToolModel.from_scene(scene, q_V=q_target)  # fail now rather than after stage 2
        if not np.all(tool_model.camera.visible(tool_points_in_camera(scene.q_T_target(), tool_model))):
            raise HandOverError(
                "the tool target would not be in view of the re-aimed camera at "
                f"{np.round(loc.p_VC, 4).tolist()} m; stage 3 could not run"
            )
        n_used = averaging_frames(loc.pictures_needed, c.max_average_frames)
        noise = dict(image_noise_sigma=loc.sigma, average_frames=n_used) if c.features == "rendered" else {}
        scenario = VisualScenario(
            q_start_deg=np.rad2deg(loc.q_V).tolist(),
            q_target_deg=np.rad2deg(q_target).tolist(),
            require_start_in_view=False,
            q_T_deg=np.rad2deg(self.q_T_start).tolist(),
            duration=self.durations["stage2_duration"],
            scene=scene,
            limits=c.limits,
            integration=c.integration,
            **noise,
        )
        dut, series, wall = simulate_visual(scenario, features=c.features)
        m = stage2_metrics(
            dut,
            series,
            scenario,
            wall,
            loc=loc,
            q_target=q_target,
            X_VC=X_VC,
            look_at=self.look_at,
            n_used=n_used,
            cap=int(c.max_average_frames),
            features=c.features,
        )
        write_timeseries(sub, series["t"], {k: v for k, v in series.items() if k != "t"})
        if c.plots:
            plot_stage2(sub, series, dut, scenario, q_target)
        q_final = series["camera_robot.state"][-1, :6]
        self.state["stage2_camera_adjustment/partial"] = m
        if not (m["stable"] and np.all(np.isfinite(q_final)) and m["checks"]["markers_seen_at_end"]["passed"]):
            raise HandOverError(
                f"stage 2 ended without a camera pose to hand over (stable: {m['stable']}, markers "
                f"valid in the final frame: {m['markers_valid_final']})"
            )
        self.state["q_V_final"] = q_final.copy()
        self.state["stage2_camera_adjustment/series"] = series
        self.state["q_T_held"] = dut.q_T.copy()
        self.summary["handover"] = {"stage2": m["handover"]}
        self.summary["averaging"] = m["averaging"]
        return m

    # -- stage 3: tool manipulation ------------------------------------------------------------------
    def stage3(self, sub) -> dict:
        c, q_V = self.config, self.state["q_V_final"]
        scenario = tool_scenario(
            "tool-scenario-1",
            scene=self.scene,
            duration=self.durations["stage3_duration"],
            q_V_deg=np.rad2deg(q_V).tolist(),
            limits=c.limits,
            integration=c.integration,
        )
        dut, series, wall = simulate_tool(scenario, features=c.features)
        m = stage3_metrics(dut, series, scenario, wall, q_V=q_V, features=c.features)
        write_timeseries(sub, series["t"], {k: v for k, v in series.items() if k != "t"})
        if c.plots:
            plot_tool_run(sub, series, dut, scenario, "full-sequence stage 3")
        self.state["stage3_tool/series"] = series
        self.summary["handover"]["stage3"] = m["handover"]
        return m

    # -- the recording --------------------------------------------------------------------------------
    def _segment(self, key: str, moving: str) -> None:
        """Queue stage ``key``'s logged joints for the replay and the run's motion (``--video``): ``moving`` robot
        from its series, the other held."""
        s = self.state.get(f"{key}/series")
        if s is None:
            return
        t, n = s["t"], len(s["t"])
        q = s[moving][:, :6]
        if moving == "camera_robot.state":
            segment = (self.t_offset, t, q, np.tile(self.state["q_T_held"], (n, 1)))
        else:
            segment = (self.t_offset, t, np.tile(self.state["q_V_final"], (n, 1)), q)
        self.motion_segments.append(segment)
        if self.meshcat is not None:
            self.segments.append((key, self.t_offset, self.t_offset + t[-1]))
            self.replays.append(segment)
        self.t_offset += float(t[-1])

    def motion(self) -> dict | None:
        """{"t", "q_V", "q_T"} of stages 2-3 back to back (stage 1's library search moves no simulated robot)."""
        if not self.motion_segments:
            return None
        t = np.concatenate([offset + t for offset, t, _, _ in self.motion_segments])
        keep = np.r_[True, np.diff(t) > 0]  # a stage's first sample repeats the previous stage's last time
        return {
            "t": t[keep],
            "q_V": np.vstack([q for _, _, q, _ in self.motion_segments])[keep],
            "q_T": np.vstack([q for _, _, _, q in self.motion_segments])[keep],
        }

    def _record(self) -> None:
        t0 = time.perf_counter()
        if self.replays:
            scene_diagram = build_scene(self.scene, self.meshcat)
            for args in self.replays:
                replay(self.meshcat, scene_diagram, *args)
        self.meshcat.StopRecording()
        self.meshcat.PublishRecording()
        save_recording(self.out, self.meshcat)
        self.summary["recording"] = {
            "path": str(self.out / "recording.html"),
            "frames_per_second": RECORDING_FPS,
            "stage_time_offsets_s": {k: [a, b] for k, a, b in self.segments},
            "how": "stage 1 live (diagram driver), stages 2-3 replayed from their logged joint trajectories",
            "wall_time_s": time.perf_counter() - t0,
        }
