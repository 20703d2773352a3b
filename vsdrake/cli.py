"""The ``vsdrake`` command.

Subcommands are registered with :func:`subcommand`; each one is a function
that takes the parsed ``argparse.Namespace`` and returns an exit status, plus
an optional ``configure(parser)`` that adds its arguments::

    vsdrake list                       # commands and scenarios
    vsdrake view --duration 4 --html scene.html [--wait]

``python -m vsdrake`` runs the same :func:`main`.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from vsdrake.config import ConfigError, read_yaml_file, short_repr
from vsdrake.diagrams.scene import build_scene, demo_trajectory, record_scene_animation
from vsdrake.diagrams.video import VIDEO_FORMATS, write_video
from vsdrake.errors import InvalidArgumentError, VsdrakeError
from vsdrake.models.scene import load_scene
from vsdrake.progress import reporting as progress_reporting
from vsdrake.scenarios.claims import collect_claims, format_claims
from vsdrake.scenarios.output import no_plots, plot_formats, prepare_out, record_outputs, save_recording, snapshot
from vsdrake.scenarios.registry import descriptions, get_scenario, parse_set
from vsdrake.scenarios.results_page import write_results_page
from vsdrake.sweeps import commands as sweep_commands

__all__ = [
    "Subcommand",
    "Scenario",
    "SUBCOMMANDS",
    "SCENARIOS",
    "subcommand",
    "build_parser",
    "main",
    "run_view",
    "check_view_options",
]


@dataclass(frozen=True)
class Subcommand:
    """One ``vsdrake`` subcommand: its help line, argument setup and action."""

    name: str
    help: str
    run: Callable[[argparse.Namespace], int]
    configure: Callable[[argparse.ArgumentParser], None] | None = None


@dataclass(frozen=True)
class Scenario:
    """A runnable demo or scenario listed by ``vsdrake list``."""

    name: str
    description: str
    command: str
    path: str | None = None


#: Registered subcommands, in the order ``vsdrake --help`` lists them.
SUBCOMMANDS: dict[str, Subcommand] = {}

#: What ``vsdrake list`` shows besides the registry's scenarios (vsdrake.scenarios.registry).
SCENARIOS: dict[str, Scenario] = {
    "scene": Scenario(
        name="scene",
        description="the reference two-robot cell (docs/scene.md): camera robot to q-bar_V, tool robot to the bolt",
        command="vsdrake view",
        path="models/scene.yaml",
    ),
}


def subcommand(name: str, help: str, configure: Callable[[argparse.ArgumentParser], None] | None = None):
    """Decorator registering ``run(args) -> int`` as ``vsdrake <name>``."""

    def register(run: Callable[[argparse.Namespace], int]):
        if name in SUBCOMMANDS:
            raise InvalidArgumentError(f"subcommand {name!r} is already registered")
        SUBCOMMANDS[name] = Subcommand(name, help, run, configure)
        return run

    return register


def build_parser() -> argparse.ArgumentParser:
    """The ``vsdrake`` argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(prog="vsdrake", description="Multi-robot visual servoing on Drake.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for cmd in SUBCOMMANDS.values():
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        if cmd.configure is not None:
            cmd.configure(p)
        p.set_defaults(_run=cmd.run)
    return parser


def main(argv=None, *, meshcat=None) -> int:
    """Entry point of ``vsdrake`` (``pyproject.toml``: ``vsdrake.cli:main``).

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).
    meshcat : Meshcat, optional
        Used by ``view`` instead of starting a new server (tests, notebooks).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    args._meshcat = meshcat
    try:
        return int(args._run(args))
    except (VsdrakeError, ValueError, OSError) as e:  # bad scene, unwritable --html, ...
        parser.exit(2, f"vsdrake {args.command}: error: {e}\n")
    return 2  # pragma: no cover


# -- list -------------------------------------------------------------------------------
@subcommand("list", "list the available commands and scenarios")
def _cmd_list(args) -> int:
    print("commands:")
    width = max(len(n) for n in SUBCOMMANDS)
    for cmd in SUBCOMMANDS.values():
        print(f"  {cmd.name:<{width}}  {cmd.help}")

    runnable = descriptions()
    print("scenarios:")
    width = max(len(n) for n in [*SCENARIOS, *runnable])
    for sc in SCENARIOS.values():
        where = f" [{sc.path}]" if sc.path else ""
        print(f"  {sc.name:<{width}}  {sc.description}{where}  (run: {sc.command})")
    for name, description in runnable.items():
        print(f"  {name:<{width}}  {description}  (run: vsdrake run {name})")
    return 0


# -- view -------------------------------------------------------------------------------
def _configure_view(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", type=Path, default=None, help="scene YAML (default: models/scene.yaml)")
    p.add_argument("--duration", type=float, default=4.0, help="animation length in seconds (default 4)")
    p.add_argument("--fps", type=float, default=30.0, help="animation frames per second (default 30)")
    p.add_argument("--html", type=Path, default=None, help="also save the recording as a static HTML file")
    p.add_argument("--wait", action="store_true", help="keep serving Meshcat until Ctrl-C")
    p.add_argument("--port", type=int, default=None, help="Meshcat port (default: the first free one from 7000)")
    marker = p.add_mutually_exclusive_group()
    marker.add_argument("--third-marker", dest="third_marker", action="store_true", default=None, help="show I3")
    marker.add_argument("--no-third-marker", dest="third_marker", action="store_false", help="hide I3")


#: ``view``'s bounds: a recording holds every body's transform per frame (memory grows with the frames).
VIEW_MAX_DURATION_S = 600.0
VIEW_MAX_FPS = 240.0
VIEW_MAX_FRAMES = 20_000
#: Unprivileged TCP ports (below 1024 needs root; Meshcat's own default range starts at 7000).
PORT_RANGE = (1024, 65535)


def check_view_options(duration, fps, port) -> None:
    """Raise InvalidArgumentError unless ``view``'s duration, fps and port are within their bounds."""
    for name, value, high, unit in (
        ("--duration", duration, VIEW_MAX_DURATION_S, " s"),
        ("--fps", fps, VIEW_MAX_FPS, ""),
    ):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value <= high):
            raise InvalidArgumentError(f"{name} must be in (0, {high:g}]{unit}; got {value!r}")
    if duration * fps > VIEW_MAX_FRAMES:
        raise InvalidArgumentError(
            f"--duration {duration:g} s at --fps {fps:g} is {duration * fps:.0f} frames, more than the "
            f"{VIEW_MAX_FRAMES} a Meshcat recording holds comfortably; lower one of them"
        )
    if port is not None and (
        isinstance(port, bool) or not isinstance(port, int) or not PORT_RANGE[0] <= port <= PORT_RANGE[1]
    ):
        raise InvalidArgumentError(
            f"--port must be an unprivileged TCP port in [{PORT_RANGE[0]}, {PORT_RANGE[1]}]; got {port!r}"
        )


def _start_meshcat(port: int | None):
    """Meshcat on ``port`` (default: the first free one from 7000); InvalidArgumentError if it cannot serve there."""
    from pydrake.geometry import Meshcat, MeshcatParams, StartMeshcat

    if port is None:
        return StartMeshcat()
    try:
        return Meshcat(MeshcatParams(port=port))
    except RuntimeError as e:  # the port is taken
        raise InvalidArgumentError(f"--port {port}: Meshcat cannot serve there ({str(e).splitlines()[0]})") from None


def run_view(
    scene=None,
    meshcat=None,
    *,
    duration: float = 4.0,
    fps: float = 30.0,
    html: Path | str | None = None,
    wait: bool = False,
    third_marker: bool | None = None,
    port: int | None = None,
    out=None,
) -> int:
    """Animate the reference scene in Meshcat and return 0.

    Builds :func:`vsdrake.diagrams.scene.build_scene`, records
    :func:`~vsdrake.diagrams.scene.demo_trajectory` (camera robot to q-bar_V,
    tool robot from out of view to q_T_target), publishes the recording,
    optionally writes it as static HTML, and returns unless ``wait``.
    """
    out = sys.stdout if out is None else out
    check_view_options(duration, fps, port)
    scene = load_scene(scene) if (scene is None or isinstance(scene, (str, Path))) else scene
    if meshcat is None:
        meshcat = _start_meshcat(port)
    print(f"Meshcat: {meshcat.web_url()}", file=out, flush=True)
    meshcat.Delete()
    meshcat.DeleteRecording()
    diagram = build_scene(scene, meshcat, third_marker=third_marker)
    times, q_V, q_T = demo_trajectory(scene, duration=duration, fps=fps)
    n = record_scene_animation(diagram, meshcat, times, q_V, q_T)
    print(f"recorded {n} frames over {duration:g} s (replay: Animations > play)", file=out, flush=True)
    if html is not None:
        html = save_recording(Path(html), meshcat)
        print(f"wrote {html}", file=out, flush=True)
    if wait:
        print("serving Meshcat; press Ctrl-C to exit", file=out, flush=True)
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
    return 0


@subcommand("view", "animate the reference scene in Meshcat (prints the URL)", _configure_view)
def _cmd_view(args) -> int:
    return run_view(
        args.scene,
        args._meshcat,
        duration=args.duration,
        fps=args.fps,
        html=args.html,
        wait=args.wait,
        third_marker=args.third_marker,
        port=args.port,
    )


# -- run --------------------------------------------------------------------------------
def _configure_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", help="scenario name (see `vsdrake list`)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: results/<name>)")
    p.add_argument("--meshcat", action="store_true", help="visualise in Meshcat and publish a recording")
    p.add_argument("--svg", action="store_true", help="also write every plot as SVG (beside its PNG)")
    p.add_argument(
        "--no-plots",
        dest="plots",
        action="store_false",
        help="write no plots (metrics, series and the results page only; each plot costs about 0.6 s)",
    )
    p.add_argument(
        "--video",
        type=Path,
        default=None,
        metavar="FILE.mp4",
        help="also render the run offscreen from a fixed viewpoint (.mp4 or .avi; robot-moving scenarios)",
    )
    p.add_argument(
        "--zeta", type=float, nargs="+", default=None, help="outer-loop damping ratio(s) (--set zetas=[...])"
    )
    p.add_argument("--method", default=None, help="controller variant, SISO scenarios (--set methods=[...])")
    p.add_argument("--duration", type=float, default=None, help="simulated time (s)")
    p.add_argument(
        "--features",
        choices=("model", "rendered"),
        default=None,
        help="image features from the analytic model or from rendered images (camera scenarios)",
    )
    p.add_argument(
        "--scenario-file", type=Path, default=None, help="YAML mapping of option: value (applied before --set)"
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field, or an entry of one as the sweeps name it, e.g. --set zeta=1.2, "
        "--set plant_camera_robot_scale.L4=0.6, --set d_q_deg[1]=0.5",
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="exit with status 1 when any of the run's claims fails (they are printed either way)",
    )
    p.add_argument(
        "--feedback-only",
        action="store_true",
        help="visual scenarios: feedback only, no feedforward (section 6.2; shorthand for --set feedforward=false)",
    )
    search = p.add_argument_group("camera-search options (shorthands for --set)")
    search.add_argument("--energy-threshold", type=float, default=None, help="E_T (W s), eqs. 4.7-4.10")
    search.add_argument("--k-est", type=float, default=None, help="K_est of eq. 4.1")
    search.add_argument("--k-sd", type=float, default=None, help="K_sd (1/m) of eqs. 4.11-4.16")
    search.add_argument("--seed", type=int, default=None, help="random seed")


def scenario_options(args) -> dict:
    """The scenario options of ``vsdrake run``'s flags: ``--scenario-file``, overridden by ``--set`` and the shorthand
    flags (a shorthand and a ``--set`` of the same option must agree); a shorthand the scenario does not take is
    refused by its flag's name. A ``--set`` option path (``plant_camera_robot_scale.L4=0.6``) is set into its
    option (:meth:`~vsdrake.scenarios.base.Scenario.resolve`, the sweeps' resolution), so the result holds plain
    options only."""
    from_file = {}
    if args.scenario_file is not None:
        path = Path(args.scenario_file)
        data = read_yaml_file(path, "--scenario-file") or {}
        if not isinstance(data, dict):
            raise ConfigError(f"--scenario-file {path}: expected a mapping of option: value, got {type(data).__name__}")
        from_file = data
    options = parse_set(args.overrides)
    shorthands = {  # option: (value, the flag as typed)
        "duration": (args.duration, f"--duration {args.duration}"),
        "features": (args.features, f"--features {args.features}"),
        "zetas": (args.zeta, "--zeta " + " ".join(map(str, args.zeta or []))),
        "methods": (None if args.method is None else [args.method], f"--method {args.method}"),
        "feedforward": (False if args.feedback_only else None, "--feedback-only"),
        "energy_threshold": (args.energy_threshold, f"--energy-threshold {args.energy_threshold}"),
        "k_est": (args.k_est, f"--k-est {args.k_est}"),
        "k_sd": (args.k_sd, f"--k-sd {args.k_sd}"),
        "seed": (args.seed, f"--seed {args.seed}"),
    }
    valid = get_scenario(args.name).options()
    for key, (value, typed) in shorthands.items():
        if value is None:
            continue
        if key not in valid:
            raise ConfigError(
                f"{typed.split()[0]} does not apply to {args.name} (it has no {key!r} option); "
                f"its options are {sorted(valid)}"
            )
        if key in options and options[key] != value:
            raise ConfigError(f"conflicting options: {typed} and --set {key}={options[key]}; give one")
        options[key] = value
    for key in sorted(set(from_file) & set(options)):
        if from_file[key] != options[key]:  # the documented layering, said out loud
            print(
                f"note: {key}={short_repr(options[key])} from the command line replaces --scenario-file's "
                f"{key}: {short_repr(from_file[key])}",
                file=sys.stderr,
            )
    # option paths (plant_camera_robot_scale.L4=0.6) set into their options, as a sweep does
    return get_scenario(args.name).resolve({**from_file, **options})


def check_video(video, scenario) -> None:
    """Refuse ``--video`` for a scenario that moves no robot, or a file type OpenCV does not write."""
    if not scenario.films:
        raise InvalidArgumentError(
            f"--video: {scenario.name} moves no robot to film; --video applies to the tool, visual, inner-loop, "
            "camera-search and full-sequence runs"
        )
    if Path(video).suffix not in VIDEO_FORMATS:
        raise InvalidArgumentError(f"--video {video}: the file must end in one of {sorted(VIDEO_FORMATS)}")


def run_scenario(
    name,
    *,
    out=None,
    meshcat=None,
    options=None,
    stream=None,
    progress_stream=None,
    video=None,
    svg: bool = False,
    plots: bool = True,
):
    """Run registered scenario ``name`` with ``options``; write its outputs to ``out``; print a summary: the
    metrics, every file written and each claim's PASS / FAIL. ``progress_stream``: where the progress of a
    long run goes (:mod:`vsdrake.progress`; None: nowhere). ``out`` is checked first
    (:func:`~vsdrake.scenarios.output.prepare_out`). ``svg``: every plot as SVG too, beside its PNG; ``plots``:
    False writes none.

    ``svg``: write every plot as SVG too. Returns the :class:`~vsdrake.scenarios.base.Result` (``claims`` judged).
    """
    stream = sys.stdout if stream is None else stream
    scenario = get_scenario(name)
    config = scenario.configure(options)  # every option checked before anything runs
    out = Path(out) if out is not None else Path("results") / name
    if video is not None:
        check_video(video, scenario)
    prepare_out(out, name, stream)  # writable, not another scenario's; this scenario's stale files removed
    before = snapshot(out)
    with (
        progress_reporting(progress_stream, name),
        plot_formats(("png", "svg") if svg else ("png",)),
        contextlib.nullcontext() if plots else no_plots(),
    ):
        result = scenario.run(config, out=out, meshcat=meshcat)
        m = result.motion if video is not None else None
        if m is not None and len(m["t"]) > 1:
            write_video(video, m["t"], m["q_V"], m["q_T"], scene=getattr(config, "scene", None))
        elif video is not None:  # e.g. a full-sequence that stopped before stage 2
            print(f"--video {video}: this run produced no motion to film; no video written", file=sys.stderr)
            video = None
    metrics = result.metrics
    keys = (
        "settling_time_s",
        "overshoot_pct",
        "steady_state_error",
        "stable",
        "converged",
        "wall_time_s",
        "sim_time_s",
    )
    print(
        f"{name}: "
        + ", ".join(
            f"{k}={metrics[k]:.4g}" if isinstance(metrics.get(k), float) else f"{k}={metrics.get(k)}"
            for k in keys
            if k in metrics
        ),
        file=stream,
    )
    result.claims = collect_claims(name, metrics, options)
    page = write_results_page(out, result, result.claims, options=options, description=scenario.description)
    written = record_outputs(out, name, before)
    if video is not None and out.resolve() not in Path(video).resolve().parents:
        written.append(Path(video))
    print(f"wrote {len(written)} file(s) to {out} (open {page.name} for the results page):", file=stream)
    for path in written:
        print(f"  {path.relative_to(out).as_posix() if out in path.parents else path}", file=stream)
    print(format_claims(result.claims), file=stream)
    if metrics.get("reconstruction"):
        print(f"reconstruction: {metrics.get('reconstruction_reason')} (docs/errata.md)", file=stream)
    return result


@subcommand("run", "run a scenario and write metrics.json, time series and plots to --out", _configure_run)
def _cmd_run(args) -> int:
    options = scenario_options(args)
    get_scenario(args.name).configure(options)  # a bad option fails before Meshcat starts
    if args.video is not None:
        check_video(args.video, get_scenario(args.name))
    if args.svg and not args.plots:
        raise ConfigError("conflicting options: --svg and --no-plots; give one")
    if args.meshcat and not get_scenario(args.name).visualises:  # before a server starts
        raise ConfigError(f"{args.name} has no Meshcat visualisation (a SISO model); drop --meshcat")
    meshcat = args._meshcat
    if args.meshcat and meshcat is None:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    result = run_scenario(
        args.name,
        out=args.out,
        meshcat=meshcat if args.meshcat or args._meshcat else None,
        options=options,
        progress_stream=sys.stderr,
        video=args.video,
        svg=args.svg,
        plots=args.plots,
    )
    if args.check and result.claims and not result.claims_passed:
        print(f"{args.name}: a claim failed (--check)", file=sys.stderr)
        return 1
    return 0


# -- sweep, report (vsdrake.sweeps.commands) ----------------------------------------------
subcommand("sweep", sweep_commands.SWEEP_HELP, sweep_commands.configure_sweep)(sweep_commands.run_sweep_command)
subcommand("report", sweep_commands.REPORT_HELP, sweep_commands.configure_report)(sweep_commands.run_report_command)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
