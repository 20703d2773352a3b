"""The shipped sweeps (sweeps/*.yaml) load, and every study expands into validated tasks.

Some studies vary plant fields that the scenario dataclasses are still gaining
(``plant_camera_robot_scale``, ``plant_mass_scale``, ``plant_rotor_inertia_scale``). While a
field is missing, its study must fail with exactly that unknown name (and the test is an
expected failure); as soon as the field exists the study must validate.
"""

import re
from pathlib import Path

import pytest

from vsdrake.sweeps.spec import SHIPPED_SWEEPS_DIR, SweepError, expand, load_sweep, parse_path
from vsdrake.sweeps.targets import get_target

PENDING_FIELDS = {"plant_camera_robot_scale", "plant_mass_scale", "plant_rotor_inertia_scale"}
SHIPPED = sorted(SHIPPED_SWEEPS_DIR.glob("*.yaml"))
STUDIES = [(path, study.name) for path in SHIPPED for study in load_sweep(path).all_studies()]


def test_the_issue_s_sweeps_are_shipped():
    assert {p.name for p in SHIPPED} >= {
        "robustness-tool.yaml",
        "robustness-visual.yaml",
        "search-sensitivity.yaml",
        "disturbance.yaml",
    }


@pytest.mark.parametrize("path, study", STUDIES, ids=[f"{p.stem}:{s}" for p, s in STUDIES])
def test_every_shipped_study_validates(path: Path, study: str):
    sweep = load_sweep(path)
    spec = next(s for s in sweep.all_studies() if s.name == study)
    target = get_target(spec.scenario or sweep.scenario)
    missing = {parse_path(p)[0] for p in spec.parameters} - set(target.options)
    if missing:
        assert missing <= PENDING_FIELDS, f"{path.name}:{study} uses unknown fields {sorted(missing)}"
        with pytest.raises(SweepError, match=r"unknown parameter\(s\) " + re.escape(repr(sorted(missing)))):
            expand(sweep, studies=[study])
        pytest.xfail(f"{target.scenario} has no {sorted(missing)} yet")
    tasks = expand(sweep, studies=[study])
    assert tasks and all(study in t.studies for t in tasks)


def test_the_dissertation_s_robustness_grids():
    tool = load_sweep(SHIPPED_SWEEPS_DIR / "robustness-tool.yaml")
    l2 = expand(tool, studies=["L2"])
    assert sorted(t.params["plant_tool_robot_scale.L2"] for t in l2) == [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3]
    assert all(t.kwargs["duration"] == 6.0 and t.kwargs["features"] == "model" for t in l2)
    assert len(expand(tool, studies=["L2xL4"])) == 81
    search = load_sweep(SHIPPED_SWEEPS_DIR / "search-sensitivity.yaml")
    k_est = expand(search, studies=["K_est"])
    assert len(k_est) == 7 * 20 and len({t.seed for t in k_est}) == 20  # the same 20 fields in every cell
    assert {t.params["k_est"] for t in k_est} == {90.0, 70.0, 50.0, 30.0, 10.0, 5.0, 1.0}
    assert all(t.kwargs["k_sd"] == 50.0 and t.kwargs["field"] == "random" for t in k_est)
