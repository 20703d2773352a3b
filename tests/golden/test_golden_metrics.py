"""The fast scenarios still produce exactly the metrics frozen in ``metrics_2026-12-17-fidelity.json``.

``metrics_2026-12-17-limits.json`` was frozen before the fidelity and speed issues (16, 17). Since then every
run writes its provenance (``reconstruction``, ``reconstruction_reason``, ``reconstructions``), the dissertation's
text no longer holds vsdrake's own goals, ``siso-zeta-opt`` (Fig. 5.23) is new, and the per-update kernels are
compiled (numba): the numbers moved only at the rounding level (``test_fidelity_and_kernels_moved_numbers_only_at_
the_rounding_level``), and with ``VSDRAKE_NO_NUMBA=1`` (the NumPy reference paths) the scenarios reproduce the
limits file to the last digit (``test_numpy_reference_paths_reproduce_the_file_frozen_before_the_kernels``).
The older comparisons below run on the reference paths too.

``metrics_2026-12-17-kinematic-dls.json`` was frozen before the actuator limits (issue 13): with ``--set
limits=ideal`` the scenarios that move a robot reproduce it to the last digit, only the limits study's keys
are new (``test_ideal_limits_reproduce_the_metrics_frozen_before_the_limits``).

Three golden files: ``metrics_2026-12-17.json`` was frozen before the reference scene's tool marker
layout changed from the dissertation's two on-axis markers to the "constellation" (docs/errata.md
V11); ``metrics_2026-12-17-constellation.json`` after it, and before eq. (6.34)'s damping followed the
arm's singularity measure instead of the feature Jacobian's (errata X4);
``metrics_2026-12-17-kinematic-dls.json`` after that. With ``--set
dls_measure=features`` the MIMO scenarios must still reproduce the second file, and with ``--set
tool_layout=dissertation`` besides the tool scenarios the first, to the last digit (only keys added
since may be new): each change moved exactly what it should, and nothing else.

The golden file was written by ``tools/freeze_golden.py`` (its header has the commit, the code
version and the package versions). Each test here re-runs one scenario the way the script does
(:func:`freeze_golden.run_scenario_metrics`: a fresh ``python -m vsdrake run NAME --out TMP``
process, every ``metrics.json`` collected, wall times and absolute paths stripped) and requires
the result to be *identical* to the golden entry: same keys, same types (1, 1.0 and True are
different), floats equal to the last bit. No tolerance: a change that moves a number, even in the
last digit, fails here and lists the key paths that moved; if the change is intended, re-freeze
(``python tools/freeze_golden.py``) and let the diff of the golden file show what changed.

Determinism: two complete freezes on the same machine (all 19 scenarios, one after the other)
gave byte-identical files, so no scenario is excluded for being non-reproducible; the only fields
that differ between runs are the stripped ones (wall times and the real-time factors derived from
them, and the temporary output paths).

Subset (measured on a 2-core x86_64 host, per scenario incl. ~2 s of process start and imports):
inner-loop-step ~3 s, tool-scenario-1..3 and visual-scenario-1..2 ~5-8 s, the five ``-printed``
scenarios ~5-6 s, camera-search ~3.5 s. Not run here, only for time (they are in the golden file;
check them with ``python tools/freeze_golden.py --compare``): the six SISO scenarios (21-28 s for
siso-visual-case1..4, 43-51 s for siso-tool-case1..2: each sweeps 6 zetas x 3 methods) and
full-sequence --features model (~24 s).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import freeze_golden  # noqa: E402

#: Scenarios under ~15 s each, checked exactly.
FAST = [
    "inner-loop-step",
    "tool-scenario-1",
    "tool-scenario-2",
    "tool-scenario-3",
    "visual-scenario-1",
    "visual-scenario-2",
    "tool-scenario-1-printed",
    "tool-scenario-2-printed",
    "tool-scenario-3-printed",
    "visual-scenario-1-printed",
    "visual-scenario-2-printed",
    "camera-search",
]


#: The tests run each scenario without its plots (``--no-plots``: about 4 s of a tool scenario's 9 s): the files
#: were frozen with them, and any metric a plot changed would show up here as a difference.
NO_PLOTS = ["--no-plots"]

#: The environment of a run on the NumPy reference paths (the code the older golden files were frozen with).
NUMPY_PATHS = {"VSDRAKE_NO_NUMBA": "1"}
#: The keys every run gained in the fidelity issue (16): its provenance.
PROVENANCE_KEYS = {"reconstruction", "reconstruction_reason", "reconstructions"}
#: The keys every tool and visual run (and full-sequence's stages 2 and 3) gained after the fidelity file: whether
#: it ended at its target (``converged``, ``converged_note``, ``markers_in_view_at_end``; no value moved). Like the
#: provenance keys they may be new against the files frozen before them.
CONVERGED_KEYS = {"converged", "converged_note", "markers_in_view_at_end"}


@pytest.fixture(scope="module")
def golden():
    return freeze_golden.load_golden()


@pytest.fixture(scope="module")
def this_repository():
    freeze_golden.check_vsdrake_is_this_repository()


# -- the comparison itself ---------------------------------------------------------------------
def test_diff_is_exact_and_names_the_key_paths():
    g = {"a": {"b": [1.0, 0.1 + 0.2], "n": 1, "s": "x"}, "gone": 0}
    assert freeze_golden.diff(g, {"a": {"b": [1.0, 0.1 + 0.2], "n": 1, "s": "x"}, "gone": 0}) == []
    last_digit = math.nextafter(0.1 + 0.2, 1.0)
    d = freeze_golden.diff(g, {"a": {"b": [1, last_digit], "n": 1.0, "s": "x"}, "new": None}, "sc")
    assert d == [
        "sc/a/b/0: golden=1.0 now=1",
        f"sc/a/b/1: golden={0.1 + 0.2!r} now={last_digit!r}",
        "sc/a/n: golden=1 now=1.0",
        "sc/gone: only in golden (0)",
        "sc/new: new (None)",
    ]
    assert freeze_golden.diff([True], [1]) == ["/0: golden=True now=1"]
    assert freeze_golden.diff([0.0], [-0.0]) == ["/0: golden=0.0 now=-0.0"]


def test_strip_removes_wall_times_and_paths_and_keeps_simulated_times():
    stripped = {}
    m = {
        "settling_time_s": 0.25,
        "sim_time_s": 2.0,
        "wall_time_s": 1.7,
        "real_time_factor": 1.2,
        "stages": {"s1": {"out": "/tmp/x/s1", "stage_wall_time_s": 3.0, "status": "completed"}},
        "recording": {"path": "/tmp/x/recording.html"},
        "runs": [{"wall_time_s": 1.0, "stable": True}],
    }
    assert freeze_golden.strip(m, "", stripped) == {
        "settling_time_s": 0.25,
        "sim_time_s": 2.0,
        "stages": {"s1": {"status": "completed"}},
        "recording": {},
        "runs": [{"stable": True}],
    }
    assert {k: v["occurrences"] for k, v in stripped.items()} == {
        "wall_time_s": 2,
        "real_time_factor": 1,
        "out": 1,
        "stage_wall_time_s": 1,
        "path": 1,
    }


# -- the golden file ---------------------------------------------------------------------------
def test_golden_file_covers_every_runnable_scenario(golden, this_repository):
    assert list(golden["scenarios"]) == sorted(freeze_golden.runnable_scenarios())
    assert set(FAST) <= set(golden["scenarios"])


def test_golden_file_is_in_the_scripts_canonical_form(golden):
    assert freeze_golden.GOLDEN.read_text() == freeze_golden.dumps(golden)


@pytest.mark.slow
@pytest.mark.parametrize("name", FAST)
def test_fast_scenario_metrics_equal_the_golden_file_exactly(name, golden, this_repository, tmp_path):
    entry = golden["scenarios"][name]
    assert entry["command"] == "vsdrake " + " ".join(freeze_golden.command(name))
    now = freeze_golden.run_scenario_metrics(name, workdir=tmp_path, extra_args=NO_PLOTS)
    differences = freeze_golden.diff(entry["metrics"], now, name)
    assert not differences, (
        f"{len(differences)} metric(s) of {name} differ from {freeze_golden.GOLDEN.name} (frozen at "
        f"{golden['header']['git_commit'][:12]}); if intended, re-freeze with `python tools/freeze_golden.py`:\n"
        + "\n".join(differences[:60])
        + ("\n..." if len(differences) > 60 else "")
    )


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tool-scenario-1", "tool-scenario-2", "tool-scenario-3"])
def test_dissertation_layout_reproduces_the_metrics_frozen_before_the_layout_change(name, this_repository, tmp_path):
    before = freeze_golden.load_golden(freeze_golden.BEFORE_CONSTELLATION)["scenarios"][name]["metrics"]
    now = freeze_golden.run_scenario_metrics(
        name,
        workdir=tmp_path,
        extra_args=["--set", "tool_layout=dissertation", "--set", "dls_measure=features", *NO_PLOTS],
        env=NUMPY_PATHS,
    )
    # (the dissertation's text lost vsdrake's own "(issue 5)" goals in issue 16: text, not numbers)
    changed = [
        d for d in freeze_golden.diff(before, now, name) if ": new (" not in d and "/dissertation_claims/" not in d
    ]
    assert not changed, "\n".join(changed[:60])


#: The reference scene's MIMO scenarios (the printed ones take the same code path; their exact equality with the
#: current golden file is checked above).
MIMO = [n for n in FAST if n.startswith(("tool-scenario", "visual-scenario")) and not n.endswith("-printed")]


@pytest.mark.slow
@pytest.mark.parametrize("name", MIMO)
def test_feature_dls_reading_reproduces_the_metrics_frozen_before_the_kinematic_one(name, this_repository, tmp_path):
    """docs/errata.md X4: eq. (6.34)'s lambda now follows the arm's singularity measure; with
    ``dls_measure=features`` (lambda from the feature Jacobian's sigma_min / sigma_1, as before) the reference
    scene's MIMO scenarios reproduce the file frozen before that change to the last digit (only new keys may
    appear)."""
    before = freeze_golden.load_golden(freeze_golden.BEFORE_KINEMATIC_DLS)["scenarios"][name]["metrics"]
    now = freeze_golden.run_scenario_metrics(
        name, workdir=tmp_path, extra_args=["--set", "dls_measure=features", *NO_PLOTS], env=NUMPY_PATHS
    )
    # (the dissertation's text lost vsdrake's own "(issue 5)" goals in issue 16: text, not numbers)
    changed = [
        d for d in freeze_golden.diff(before, now, name) if ": new (" not in d and "/dissertation_claims/" not in d
    ]
    assert not changed, "\n".join(changed[:60])


#: The limits study's keys (issue 13): the only ones an ideal run may add to the file frozen before the limits.
LIMITS_STUDY_KEYS = {
    "limits",
    "time_to_1mm_s",
    "time_to_0_5px_s",
    "time_to_0_1deg_s",
    "peak_speed_fraction",
    "peak_torque_fraction",
    "peak_current_fraction",
    "peak_voltage_fraction",
    "energy_j",
    "limit_fractions_per_joint",
    "limits_note",
    "feedforward_move",
    "limits_study",
}


def test_ideal_limits_reproduce_the_metrics_frozen_before_the_limits():
    """docs/limits.md: ``limits: ideal`` (the default) is the dissertation's unlimited model. The file frozen
    right after the limits (then the golden file, which the tests above reproduced exactly with the default)
    holds every value of the file frozen before the limits to the last digit, in every one of the 19 scenarios;
    only the limits study's keys are new."""
    before = freeze_golden.load_golden(freeze_golden.BEFORE_LIMITS)["scenarios"]
    after = freeze_golden.load_golden(freeze_golden.BEFORE_FIDELITY)["scenarios"]
    assert set(before) == set(after)
    added = set()
    for name, entry in before.items():
        differences = freeze_golden.diff(entry["metrics"], after[name]["metrics"], name)
        changed = [d for d in differences if ": new (" not in d]
        assert not changed, "\n".join(changed[:60])
        added |= {d.split(": new (")[0].rsplit("/", 1)[-1] for d in differences}
    assert added <= LIMITS_STUDY_KEYS, sorted(added - LIMITS_STUDY_KEYS)
    assert {"time_to_1mm_s", "peak_torque_fraction", "energy_j"} <= added  # reported for the ideal runs too


#: The largest change of any number between the file frozen before the compiled kernels and the golden file, in
#: the metric's own unit (mm, deg, px, s, ...). The kernels agree with the NumPy paths to 1e-9 per update
#: (tests/test_compiled_kernels.py); over a closed-loop run that difference is carried to the metrics, most of all
#: through arccos near 1 (orientation errors of 1e-4 deg): measured at most 5.1e-8 (visual-scenario-2-printed's
#: final orientation error), 1.7e-9 deg in tool-scenario-2 (docs/errata.md X10).
ROUNDING_LEVEL = 1e-7


def _numbers(a, b, path=""):
    """(path, a, b) of every pair of numbers at the same key path of two metric trees."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in set(a) & set(b):
            yield from _numbers(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            yield from _numbers(x, y, f"{path}/{i}")
    elif isinstance(a, float) and isinstance(b, float):
        yield path, a, b


def test_fidelity_and_kernels_moved_numbers_only_at_the_rounding_level(golden):
    """From the limits file to the golden file (issues 16, 17): only the provenance keys (and the later
    :data:`CONVERGED_KEYS`) are new, only the two
    goals attributed to the dissertation ("(issue 5)") left its text, siso-zeta-opt is a new scenario, and no
    number moved by more than :data:`ROUNDING_LEVEL`."""
    before = freeze_golden.load_golden(freeze_golden.BEFORE_FIDELITY)["scenarios"]
    now = golden["scenarios"]
    assert set(now) - set(before) == {"siso-zeta-opt"} and set(before) <= set(now)
    worst = (0.0, "")
    for name, entry in before.items():
        for d in freeze_golden.diff(entry["metrics"], now[name]["metrics"], name):
            key_path = d.split(": ")[0]
            if ": new (" in d:
                assert key_path.rsplit("/", 1)[-1] in PROVENANCE_KEYS | CONVERGED_KEYS, d
            elif "/dissertation_claims/" in key_path:  # the text, not numbers (issue 16, item 6)
                assert ": only in golden (" not in d or "(issue 5)" in d, d
            else:
                assert ": golden=" in d, d
        for path, a, b in _numbers(entry["metrics"], now[name]["metrics"], name):
            if not (math.isnan(a) and math.isnan(b)) and abs(a - b) > worst[0]:
                worst = (abs(a - b), path)
    assert worst[0] <= ROUNDING_LEVEL, worst


#: The scenarios the compiled visual maps and phi (issue 17) run through: the visual loops, and full-sequence's stage 2
#: (the camera adjustment). Their numbers may move at the rounding level; every other scenario's may not move at all.
VISUAL_KERNEL_SCENARIOS = {"visual-scenario-1", "visual-scenario-2", "full-sequence"}


def test_speed_issue_moved_only_the_visual_runs_and_only_at_the_rounding_level(golden):
    """From the file frozen before (the fidelity file) to the golden file: the one-call controller update is bit-equal
    to the step-by-step one (tests/test_compiled_kernels.py), so no tool run moved in any digit; the compiled visual
    maps and phi agree with the NumPy paths to 1e-9 per update, so the visual runs moved by at most
    :data:`ROUNDING_LEVEL`; the only new keys are :data:`CONVERGED_KEYS` (in every MIMO run); the only changed
    texts are the visual scenarios' "all nine matched" (docs/errata.md R5)."""
    before = freeze_golden.load_golden(freeze_golden.BEFORE_SPEED)["scenarios"]
    now = golden["scenarios"]
    assert set(now) == set(before)
    moved, worst = set(), (0.0, "")
    for name, entry in before.items():
        for d in freeze_golden.diff(entry["metrics"], now[name]["metrics"], name):
            key_path = d.split(": ")[0]
            if ": new (" in d:
                assert key_path.rsplit("/", 1)[-1] in CONVERGED_KEYS, d
            elif "/dissertation_claims/" in key_path or key_path.endswith("/claim"):  # texts (errata R5)
                assert name.startswith("visual-scenario") or name == "full-sequence", d
            else:
                assert ": golden=" in d, d
                moved.add(name)
        for path, a, b in _numbers(entry["metrics"], now[name]["metrics"], name):
            if not (math.isnan(a) and math.isnan(b)) and abs(a - b) > worst[0]:
                worst = (abs(a - b), path)
    assert moved <= VISUAL_KERNEL_SCENARIOS, sorted(moved - VISUAL_KERNEL_SCENARIOS)
    assert worst[0] <= ROUNDING_LEVEL, worst


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tool-scenario-2", "visual-scenario-2"])
def test_numpy_reference_paths_reproduce_the_file_frozen_before_the_kernels(name, this_repository, tmp_path):
    """With ``VSDRAKE_NO_NUMBA=1`` a run takes the NumPy paths the limits file was frozen with: every value of
    that file comes back to the last digit (the kernels' changes above are theirs alone), only the provenance
    keys (and the later :data:`CONVERGED_KEYS`) are new."""
    before = freeze_golden.load_golden(freeze_golden.BEFORE_FIDELITY)["scenarios"][name]["metrics"]
    now = freeze_golden.run_scenario_metrics(name, workdir=tmp_path, extra_args=NO_PLOTS, env=NUMPY_PATHS)
    changed = [
        d
        for d in freeze_golden.diff(before, now, name)
        if not (": new (" in d and d.split(": ")[0].rsplit("/", 1)[-1] in PROVENANCE_KEYS | CONVERGED_KEYS)
        and "/dissertation_claims/" not in d
    ]
    assert not changed, "\n".join(changed[:60])
