"""The package works installed from its wheel, outside the checkout (issue 12, item 4).

Builds the wheel (``pip wheel --no-deps``), installs it into a fresh venv in a temporary directory,
and runs one scenario and one sweep there, from a working directory outside the repository. The
venv borrows the test environment's *dependencies* through a ``.pth`` line naming its
site-packages (a plain path: the editable vsdrake's own ``.pth`` finder there is not processed, so
``import vsdrake`` can only find the wheel's copy; the test checks that), which keeps the test to
seconds instead of a second install of Drake.
"""

import json
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp / "dist"), str(ROOT)],
        check=True,
        cwd=tmp,
    )
    (wheel,) = (tmp / "dist").glob("vsdrake-*.whl")
    subprocess.run([sys.executable, "-m", "venv", str(tmp / "venv")], check=True)
    python = tmp / "venv" / "bin" / "python"
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(purelib, "_vsdrake_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True)
    work = tmp / "work"
    work.mkdir()
    return python, Path(purelib), work


def _run(python, work, *args):
    return subprocess.run([str(python), "-m", "vsdrake", *args], cwd=work, capture_output=True, text=True)


def test_the_wheel_is_the_vsdrake_that_runs(wheel_env):
    python, purelib, work = wheel_env
    where = subprocess.run(
        [
            str(python),
            "-c",
            "import vsdrake, vsdrake.resources as r; print(vsdrake.__file__); "
            "print(r.data_dir('models')); print(r.data_dir('sweeps'))",
        ],
        cwd=work,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    assert all(Path(p).is_relative_to(purelib) for p in where), where
    assert not any(Path(p).is_relative_to(ROOT) for p in where)


def test_a_scenario_runs_from_the_wheel(wheel_env):
    python, _, work = wheel_env
    proc = _run(python, work, "run", "tool-scenario-1", "--duration", "0.2", "--out", "t1")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((work / "t1" / "metrics.json").read_text())
    assert metrics["stable"] is True and metrics["tool_layout"] == "constellation"


def test_a_shipped_sweep_runs_from_the_wheel(wheel_env):
    python, purelib, work = wheel_env
    sweep = purelib / "vsdrake" / "_data" / "sweeps" / "disturbance.yaml"
    proc = _run(
        python,
        work,
        "sweep",
        str(sweep),
        "--study",
        "table-7.1-direction",
        "--limit",
        "1",
        "--workers",
        "1",
        "--progress",
        "none",
        "--out",
        "sw",
    )
    assert proc.returncode == 0, proc.stderr
    assert "1 ok, 0 failed" in proc.stdout
