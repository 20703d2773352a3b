"""Write (or check) the generated model files in ``models/``.

The generator is the source of truth; the committed files are its output for
the nominal IRB 4600 and the default scene (``models/scene.yaml``)::

    python -m vsdrake.models.generate            # rewrite models/*.urdf, *.sdf
    python -m vsdrake.models.generate --check    # exit 1 if any file is stale
    python -m vsdrake.models.generate --robot --scale L2=1.1 --name perturbed > p.urdf

``tests/models/test_irb4600_model.py`` asserts the committed files equal a
fresh generation.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vsdrake.kinematics import IRB4600
from vsdrake.models.cell import cell_sdf, reference_markers_sdf, screwdriver_sdf, zed2_sdf
from vsdrake.models.irb4600 import LENGTH_NAMES, ModelError, irb4600_urdf, scaled_parameters
from vsdrake.models.scene import Scene, load_scene
from vsdrake.resources import data_dir

__all__ = ["MODELS_DIR", "generated_models", "write_models", "stale_models", "parse_scale", "main"]

MODELS_DIR = data_dir("models")


def generated_models(scene: Scene | None = None) -> dict[str, str]:
    """File name -> text of every generated model, for ``scene`` (default: models/scene.yaml).

    ``screwdriver.sdf`` has the two markers I1, I2 and ``screwdriver_i3.sdf``
    adds the off-axis I3, independent of ``scene.tool.use_third_marker``.
    """
    scene = load_scene() if scene is None else scene
    return {
        "irb4600.urdf": irb4600_urdf(IRB4600, name="irb4600"),
        "zed2.sdf": zed2_sdf(),
        "screwdriver.sdf": screwdriver_sdf(scene.tool, third_marker=False, marker_diameter=scene.marker_diameter),
        "screwdriver_i3.sdf": screwdriver_sdf(scene.tool, third_marker=True, marker_diameter=scene.marker_diameter),
        "markers.sdf": reference_markers_sdf(scene),
        "cell.sdf": cell_sdf(scene),
    }


def write_models(out_dir: Path | str = MODELS_DIR, scene: Scene | None = None) -> list[Path]:
    """Write :func:`generated_models` into ``out_dir``; return the paths written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for fname, text in generated_models(scene).items():
        path = out_dir / fname
        path.write_text(text)
        paths.append(path)
    return paths


def stale_models(out_dir: Path | str = MODELS_DIR, scene: Scene | None = None) -> list[str]:
    """Names of files in ``out_dir`` that are missing or differ from a fresh generation."""
    out_dir = Path(out_dir)
    stale = []
    for fname, text in generated_models(scene).items():
        path = out_dir / fname
        if not path.is_file() or path.read_text() != text:
            stale.append(fname)
    return stale


def parse_scale(items) -> dict[str, float]:
    """``["L2=1.1", "L4=0.95"]`` -> ``{"L2": 1.1, "L4": 0.95}``.

    Raises
    ------
    ModelError
        For a malformed item, an unknown length name or a bad factor.
    """
    factors: dict[str, float] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep:
            raise ModelError(f"--scale expects NAME=FACTOR (e.g. L2=1.1); got {item!r}")
        name = name.strip()
        if name not in LENGTH_NAMES:
            raise ModelError(f"unknown robot length name {name!r}; valid names are {list(LENGTH_NAMES)}")
        try:
            factors[name] = float(value)
        except ValueError:
            raise ModelError(f"scale factor for {name} must be a number; got {value!r}") from None
    scaled_parameters(factors)  # validates the factors
    return factors


def _build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m vsdrake.models.generate",
        description="Generate the vsdrake model files (IRB 4600 URDF, ZED 2, screwdriver, markers, cell).",
    )
    p.add_argument("--out-dir", type=Path, default=MODELS_DIR, help="output folder (default: models/)")
    p.add_argument("--scene", type=Path, default=None, help="scene YAML (default: models/scene.yaml)")
    p.add_argument("--check", action="store_true", help="only check that the files are up to date")
    p.add_argument(
        "--robot",
        action="store_true",
        help="print one IRB 4600 URDF to stdout instead (see --scale, --name)",
    )
    p.add_argument(
        "--scale",
        action="append",
        metavar="NAME=FACTOR",
        help=f"with --robot: multiply a D-H length, one of {', '.join(LENGTH_NAMES)} (repeatable)",
    )
    p.add_argument("--name", default="irb4600", help="with --robot: the <robot name>")
    return p


def main(argv=None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        if args.scale and not args.robot:
            raise ModelError("--scale only applies with --robot (the committed files are nominal)")
        if args.robot:
            params = scaled_parameters(parse_scale(args.scale))
            sys.stdout.write(irb4600_urdf(params, name=args.name))
            return 0
        scene = load_scene(args.scene) if args.scene else None
        if args.check:
            stale = stale_models(args.out_dir, scene)
            if stale:
                print(f"stale model files in {args.out_dir}: {', '.join(stale)}")
                print("run: python -m vsdrake.models.generate")
                return 1
            print(f"model files in {args.out_dir} are up to date")
            return 0
        for path in write_models(args.out_dir, scene):
            print(f"wrote {path}")
        return 0
    except (ModelError, ValueError) as e:
        parser.error(str(e))
    return 2  # pragma: no cover  (parser.error exits)


if __name__ == "__main__":
    sys.exit(main())
