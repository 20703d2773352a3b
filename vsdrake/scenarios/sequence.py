"""The ``full-sequence`` scenario: the three stages of Figs. 2.2-2.3 in one run (issue 6, item 7).

stage 1, search (chapter 4)
    :func:`~vsdrake.scenarios.camera_location.locate_camera`'s search, by default on the simulated robot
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
(``metrics.json`` and plots; stages 2-3 also ``timeseries.csv``), a summary ``OUT/metrics.json``
(found node and pose, the joints handed over at each stage, per-stage checks and wall times)
and one Meshcat recording ``OUT/recording.html``.

Status and checks. A stage is ``completed`` or ``failed``. It fails if it raises, or if it
cannot hand over: stage 2 must end stable with R1..R3 detected in its final frame, and the
re-aimed camera must be able to see the tool target (checked before stage 2 runs; stage 3's
builder checks it again at the final joints). A failed stage writes its ``metrics.json`` with
``status: failed``, the error and what it had measured; the later stages are not run, the summary
says which stage failed, and :meth:`SequenceRun.run` raises :class:`SequenceError` after writing it. A
completed stage also carries ``checks``: its numbers next to the dissertation's claims (stage 2:
section 7.2's 0.5 px; stage 3: tool-scenario-1's settling < 0.3 s, 1 mm, 0.1 deg), each with a
verdict. A missed claim is reported (``passed: false``), not an error: the hand-over is valid.

The recording. A ``MeshcatVisualizer`` records each frame at its context's time, so three
simulations that each start at t = 0 would overwrite one another's frames; and
``Meshcat.StartRecording`` discards the frames recorded so far (pydrake 1.51.1, checked), so the
stages cannot each open their own session either. The run opens one recording session
(:class:`~vsdrake.scenarios.sequence_runner.StageRunner`).
Stage 1 (diagram driver) records live through its own ``MeshcatVisualizer`` on [0, T1]. Stages
2 and 3 are simulated without Meshcat, exactly as their stand-alone runners do, and their logged
joint trajectories are replayed afterwards into the same animation at [T1, T1 + T2] and
[T1 + T2, T1 + T2 + T3] through a :func:`~vsdrake.diagrams.scene.build_scene` visualizer (same
geometry paths) at 64 frames/s. The robot a stage holds (the tool robot in stage 2, the camera
robot in stage 3) is drawn at its held reference, where it starts at rest. With the library
search driver no robot moves in stage 1 and the recording starts at stage 2.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError, check_choice
from vsdrake.diagrams.simulation import Integration, resolve_integration
from vsdrake.models.limits import LimitsSpec, resolve_limits
from vsdrake.scenarios.base import Scenario
from vsdrake.scenarios.registry import get_scenario, scenarios_of
from vsdrake.scenarios.sequence_runner import StageRunner
from vsdrake.scenarios.sequence_stages import STAGES, SequenceError, averaging_frames

__all__ = ["STAGES", "SequenceConfig", "SequenceError", "SequenceRun", "run"]

FEATURES = ("model", "rendered")
SEARCH_MODES = ("fast", "rendered")
SEARCH_DRIVERS = ("library", "diagram")

_DEFAULT_STAGE_DURATION_S = 2.0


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
        Write the stages' plots (stage 1: the search path and per-step N and energy; stages 2-3: the MIMO
        runs' plot sets).
    max_search_time : float
        Simulated-time limit of stage 1's diagram driver (s).
    limits : {"ideal", "irb4600"} or a limits mapping
        Actuator limits of every stage (docs/limits.md): stage 1's simulated moves (diagram driver), stage 2's
        and stage 3's planned moves, limited feedback and saturating drives. Give longer stage durations.
    integration : str or Integration
        How stages 2 and 3 are integrated (the MIMO runs' ``integration`` option; docs/performance.md).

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
    limits: str | LimitsSpec = "ideal"
    #: Stages 2 and 3's integration (the MIMO runs' ``integration`` option; docs/performance.md).
    integration: str | Integration = "continuous"

    def __post_init__(self):
        check_choice("features", self.features, FEATURES)
        check_choice("search_mode", self.search_mode, SEARCH_MODES)
        check_choice("search_driver", self.search_driver, SEARCH_DRIVERS)
        check_choice("field", self.field, ("dissertation", "two_minima", "random"))
        averaging_frames(1, self.max_average_frames)  # validates the cap
        resolve_limits(self.limits)  # LimitsError names what is wrong
        resolve_integration(self.integration)  # ConfigError names what is wrong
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
    films = True  # stages 2-3 (Result.motion)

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
            runner = StageRunner(self.name, config, Path(out), meshcat, provenance=self.provenance(config))
            summary, series = runner.run()
        else:  # the stages write as they go: into a directory that is dropped, and nothing is recorded
            config = replace(config, record=False)
            with tempfile.TemporaryDirectory(prefix="vsdrake-sequence-") as tmp:
                runner = StageRunner(self.name, config, Path(tmp), meshcat, provenance=self.provenance(config))
                summary, series = runner.run()
        result = self.result(config, summary, series, out)
        result.motion = runner.motion()
        return result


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
