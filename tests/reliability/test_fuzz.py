"""Seeded fuzzing of the entry points: every malformed input gets a specific vsdrake error, fast and small.

A fixed seed draws at least 200 malformed inputs (``N_CASES`` per family): ``--set`` values for every kind of
option of every registered scenario, ``--scenario-file`` files, scene files (on disk and as ``--set
scene=...``), sweep files (through ``plan``, what ``vsdrake sweep`` does before anything runs) and API
calls (kinematics, the limits model, ``vsdrake.run``, the marker detector). Each must raise a
:class:`~vsdrake.errors.VsdrakeError` with a one-paragraph message, within :data:`TIME_CAP_S`, and the
whole run must stay within :data:`MEMORY_CAP_MB` of extra resident memory. Not allowed: another library's
exception, a hang, a silent success (the input is malformed by construction), or a huge message.
"""

from __future__ import annotations

import copy
import json
import random
import resource
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml
from input_helpers import BOMB, run_options

import vsdrake
from vsdrake.bounds import OPTION_BOUNDS
from vsdrake.errors import VsdrakeError
from vsdrake.kinematics.dh import forward_kinematics
from vsdrake.kinematics.ik import ik_branches, inverse_kinematics
from vsdrake.models.limits import resolve_limits
from vsdrake.models.scene import DEFAULT_SCENE_PATH, load_scene
from vsdrake.scenarios.registry import catalog, get_scenario
from vsdrake.sweeps.runner import plan
from vsdrake.vision.detection import as_rgb

SEED = 20261217
N_CASES = {"set": 120, "scenario_file": 25, "scene": 45, "sweep": 60, "api": 50}
TIME_CAP_S = 20
MEMORY_CAP_MB = 1500
MAX_MESSAGE = 2000

BROKEN_YAML = [
    "[1",
    "{a: 1",
    "a: b: c",
    "'unterminated",
    "- a\n b: c",
    "\tzeta: 1",
    "&a [*a]",
    "*undefined",
    "!!binary xyz",
]
PYTHON_TAGS = ["!!python/object/apply:os.system ['true']", "!!python/name:os.system", "!!python/tuple [1]"]

_FLOAT_BAD = ["abc", ".nan", ".inf", "-.inf", "1e400", "[1, 2]", "{a: 1}", "true", "'1.0'"]
_INT_BAD = ["1.5", "abc", "true", ".nan", "[1]", "1e3"]
_BOOL_BAD = ["maybe", "2", "[true]", "{a: b}", "1.5"]
_STR_BAD = ["[1, 2]", "{a: 1}", "3.5", "true", "zz-not-a-choice"]
_LIST_BAD = ["abc", "5", "[abc, 1]", "[.nan, 0, 0, 0, 0, 0]", "{a: 1}", "[[1], 2]"]
_LIMITS_BAD = ["bogus", "{preset: bogus}", "{speed_deg_s: abc}", "[1]", "5", "{bogus: 1}"]
_SCENE_BAD = ["1", "[1]", "{bogus_key: 1}", "abc", "{camera: 5}"]
_MATRIX_BAD = ["abc", "[[1, 2], [3]]", "[[.nan]]", "5", "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [1, 2, 3, 4]]"]


def _bad_values(name: str, hint) -> list[str]:
    """``--set`` texts that are invalid for option ``name`` of type ``hint``."""
    h = str(hint)
    if "LimitsSpec" in h:
        out = list(_LIMITS_BAD)
    elif "Scene" in h:
        out = list(_SCENE_BAD)
    elif "ndarray" in h or "list[list" in h:
        out = list(_MATRIX_BAD)
    elif "list" in h or "tuple" in h:
        out = list(_LIST_BAD)
    elif "dict" in h:
        out = ["[1, 2]", "5", "abc"]
    elif "bool" in h:
        out = list(_BOOL_BAD)
    elif "float" in h:
        out = list(_FLOAT_BAD)
    elif "int" in h:
        out = list(_INT_BAD)
    elif "str" in h:
        out = list(_STR_BAD)
    else:  # pragma: no cover - a new kind of option: fuzz it with the generic bad values
        out = ["[1", "{a: 1}"]
    bound = OPTION_BOUNDS.get(name)
    if bound is not None and ("list" not in h and "tuple" not in h):
        out += [repr(bound.high * 10 + 1), repr(bound.low - 1 if bound.closed_low else bound.low)]
    return out + BROKEN_YAML[:3] + PYTHON_TAGS[:1]


# -- the case families -----------------------------------------------------------------------------------
def set_cases(rng: random.Random, n: int):
    names = sorted(catalog())
    syntax = ["noequals", "=1", "9x=1", "a b=1", "zeta=" + "9" * 20_000, f"scene={{{BOMB.replace(chr(10), ', ')}}}"]
    cases = []
    for k in range(n):
        name = rng.choice(names)
        options = get_scenario(name).options()
        if k % 10 == 9:
            item = rng.choice(syntax + [f"no_such_option_{rng.randrange(10**6)}=1"])
        else:
            option = rng.choice(sorted(options))
            item = f"{option}={rng.choice(_bad_values(option, options[option]))}"
        cases.append((f"set {name} {item[:60]}", lambda name=name, item=item: run_options([name, "--set", item])))
    return cases


def scenario_file_cases(rng: random.Random, n: int, tmp: Path):
    cases = []
    for k in range(n):
        name = rng.choice(sorted(catalog()))
        options = get_scenario(name).options()
        option = rng.choice(sorted(options))
        kind = k % 5
        if kind == 0:
            text = f"{option}: {rng.choice(_bad_values(option, options[option]))}\n"
        elif kind == 1:
            text = rng.choice(["[1, 2, 3]\n", "just text\n", "42\n"])
        elif kind == 2:
            text = BOMB + "\n"
        elif kind == 3:
            text = rng.choice(BROKEN_YAML) + "\n"
        else:
            text = f"{option}: {PYTHON_TAGS[k % len(PYTHON_TAGS)]}\n"
        path = tmp / f"scenario-{k}.yaml"
        path.write_text(text)
        cases.append(
            (
                f"scenario-file {name} {text[:50]!r}",
                lambda name=name, path=path: run_options([name, "--scenario-file", str(path)]),
            )
        )
    return cases


def _leaves(node, prefix=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, (*prefix, key))
    elif isinstance(node, list) and node and all(isinstance(v, (int, float)) for v in node):
        yield prefix, node  # a numeric vector: a leaf of its own
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _leaves(value, (*prefix, i))
    else:
        yield prefix, node


def _set_path(node, path, value):
    for step in path[:-1]:
        node = node[step]
    node[path[-1]] = value


def _mutated_scene(rng: random.Random, base: dict):
    """A scene mapping made invalid by one mutation (a wrong type, a non-finite number or an unknown key)."""
    data = copy.deepcopy(base)
    leaves = [(p, v) for p, v in _leaves(data) if isinstance(v, (int, float, list)) and not isinstance(v, bool)]
    path, value = rng.choice(leaves)
    kind = rng.randrange(4)
    if kind == 0:
        _set_path(data, path, "abc")
    elif kind == 1:
        bad = rng.choice([float("nan"), float("inf")])
        _set_path(data, path, [bad] * len(value) if isinstance(value, list) else bad)
    elif kind == 2:
        _set_path(data, path, {"nested": [1, 2]})
    else:
        parent = data
        for step in path[:-1]:
            parent = parent[step]
        if isinstance(parent, dict):
            parent[f"unknown_key_{rng.randrange(1000)}"] = 1.0
        else:
            _set_path(data, path, "abc")
    return data


def scene_cases(rng: random.Random, n: int, tmp: Path):
    base = yaml.safe_load(Path(DEFAULT_SCENE_PATH).read_text())
    cases = []
    for k in range(n):
        kind = k % 5
        path = tmp / f"scene-{k}.yaml"
        if kind in (0, 1, 2):
            data = _mutated_scene(rng, base)
            if kind == 2:  # the same, as a --set value (JSON is YAML)
                item = "scene=" + json.dumps(data).replace("NaN", ".nan").replace("Infinity", ".inf")
                cases.append(
                    (f"set scene mutated #{k}", lambda item=item: run_options(["tool-scenario-1", "--set", item]))
                )
                continue
            path.write_text(yaml.safe_dump(data))
        elif kind == 3:
            raw = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
            path.write_bytes(raw if not raw.isascii() else raw + b"\xff")
        else:
            text = Path(DEFAULT_SCENE_PATH).read_text()
            cut = rng.randrange(len(text) // 4, len(text))
            path.write_text(rng.choice([BOMB, "\t" + text, text[:cut] + "\n  : [", "- " + text]))
        cases.append((f"scene file #{k}", lambda path=path: load_scene(path)))
    return cases


_SWEEP_BASE = {"scenario": "tool-scenario-1", "base": {"duration": 0.1}, "parameters": {"zeta": [1.0, 2.0]}}
_BAD_SPECS = [
    {"grid": {"start": 0, "stop": 1}},
    {"grid": {"start": 0, "stop": 1, "num": 0}},
    {"grid": {"start": 0, "stop": 1, "step": 0}},
    {"grid": {"start": 1, "stop": 0, "step": 0.1}},
    {"grid": {"start": 0, "stop": 1, "num": 5, "log": True}},
    {"grid": {"start": ".nan", "stop": 1, "num": 3}},
    {"grid": {"start": 0.1, "stop": 1e12, "step": 1}},
    {"uniform": [2, 1]},
    {"loguniform": [0, 1]},
    {"normal": {"mean": 0, "std": -1}},
    {"choice": []},
    {"values": []},
    {"values": [1.0], "grid": {"start": 0, "stop": 1, "num": 2}},
    {"values": ["abc"]},
    {"values": [1e300]},
    {"times": [1.0]},
    "abc",
    5,
]


def _mutated_sweep(rng: random.Random, k: int):
    data = copy.deepcopy(_SWEEP_BASE)
    kind = k % 6
    if kind == 0:
        data["parameters"] = {"zeta": rng.choice(_BAD_SPECS)}
    elif kind == 1:
        data[rng.choice(["scenario", "combine", "samples", "retries", "seed", "metrics", "bogus_key"])] = rng.choice(
            ["no-such-scenario", -1, 0, [], "cartesian", 1.5, {"a": 1}]
        )
        if data.get("scenario") in (0, 1.5, -1):
            data["scenario"] = "python:os:system"
    elif kind == 2:
        data["parameters"] = {rng.choice(["no_such_option", "zeta.x", "d_q_deg[9]", "1bad", "scene..camera"]): [1.0]}
    elif kind == 3:
        data["parameters"] = {f"d_q_deg[{i}]": {"grid": {"start": 0, "stop": 1, "num": 1000}} for i in range(3)}
    elif kind == 4:
        data["base"] = {
            rng.choice(["omega_n", "duration", "controller_period", "camera_fps"]): rng.choice(["abc", 1e9, -1.0, [1]])
        }
    else:
        return rng.choice([BOMB, "- a\n- b", "scenario: [", "42", PYTHON_TAGS[0]])
    return data


def sweep_cases(rng: random.Random, n: int, tmp: Path):
    cases = []
    for k in range(n):
        data = _mutated_sweep(rng, k)
        path = tmp / f"sweep-{k}.yaml"
        path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
        cases.append((f"sweep #{k}: {path.read_text()[:60]!r}", lambda path=path: plan(path)))
    return cases


def _random_pose(rng: random.Random, reachable: bool = False):
    kind = rng.randrange(6)
    if reachable and kind == 3:
        kind = 0
    X = forward_kinematics(np.array([rng.uniform(-1, 1) for _ in range(6)]))
    if kind == 0:
        X[:3, :3] = np.array([[rng.uniform(-2, 2) for _ in range(3)] for _ in range(3)])
    elif kind == 1:
        X[3] = [rng.uniform(-1, 1) for _ in range(3)] + [rng.uniform(2, 5)]
    elif kind == 2:
        X[rng.randrange(4), rng.randrange(4)] = rng.choice([np.nan, np.inf])
    elif kind == 3:
        X[:3, 3] = [rng.uniform(50, 100) for _ in range(3)]  # far out of reach
    elif kind == 4:
        return rng.choice([np.eye(3), np.zeros((4, 4, 4)), "pose", None, [[1, 2], [3, 4]], [["a"] * 4] * 4])
    else:
        X[:3, :3] *= -1  # a reflection
    return X


def api_cases(rng: random.Random, n: int):
    names = sorted(catalog())
    cases = []
    for k in range(n):
        kind = k % 6
        if kind in (0, 1):
            solver = inverse_kinematics if kind == 0 else ik_branches
            X = _random_pose(rng, reachable=solver is ik_branches)  # ik_branches marks unreachable rows NaN
            cases.append((f"{solver.__name__} #{k}", lambda solver=solver, X=X: solver(X)))
        elif kind == 2:
            q = rng.choice([[0.0] * 5, [np.nan] * 6, "q", None, [[0.0] * 6] * 2 + [[0.0] * 5], [0, 0, "a", 0, 0, 0]])
            cases.append((f"forward_kinematics #{k}", lambda q=q: forward_kinematics(q)))
        elif kind == 3:
            spec = rng.choice(["bogus", {"preset": "x"}, {"speed_deg_s": "fast"}, {"torque_nm": [-1] * 6}, 5, [1, 2]])
            cases.append((f"resolve_limits {spec!r}", lambda spec=spec: resolve_limits(spec)))
        elif kind == 4:
            name = rng.choice(names + ["no-such-scenario"])
            options = get_scenario(name).options() if name in catalog() else {"zeta": float}
            option = rng.choice(sorted(options))
            value = yaml.safe_load(
                rng.choice([v for v in _bad_values(option, options[option]) if v not in BROKEN_YAML + PYTHON_TAGS])
            )
            cases.append(
                (
                    f"vsdrake.run {name} {option}={value!r}"[:90],
                    lambda name=name, o={option: value}: vsdrake.run(name, **o),
                )
            )
        else:
            image = rng.choice([np.zeros((10, 10, 7)), np.full((8, 8, 3), np.nan), "image", np.zeros((4,)), None])
            cases.append((f"as_rgb #{k}", lambda image=image: as_rgb(image)))
    return cases


# -- running them ------------------------------------------------------------------------------------------
class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang


def _outcome(call) -> tuple[str, str]:
    """("vsdrake", message) | ("other", traceback summary) | ("success", repr) | ("hang", "")."""
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(TIME_CAP_S)
    try:
        result = call()
        return "success", repr(result)[:200]
    except _Hang:
        return "hang", ""
    except VsdrakeError as e:
        return "vsdrake", str(e)
    except Exception as e:  # noqa: BLE001 - what the test is looking for
        return "other", f"{type(e).__module__}.{type(e).__name__}: {str(e)[:300]}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def all_cases(tmp: Path):
    rng = random.Random(SEED)
    return (
        set_cases(rng, N_CASES["set"])
        + scenario_file_cases(rng, N_CASES["scenario_file"], tmp)
        + scene_cases(rng, N_CASES["scene"], tmp)
        + sweep_cases(rng, N_CASES["sweep"], tmp)
        + api_cases(rng, N_CASES["api"])
    )


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fuzz")
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    results = [(label, *_outcome(call)) for label, call in all_cases(tmp)]
    growth_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    return results, growth_mb


def test_at_least_200_seeded_cases(outcomes, tmp_path):
    results, _ = outcomes
    assert len(results) >= 200
    assert [label for label, *_ in results] == [label for label, _ in all_cases(tmp_path)]  # the seed fixes them


def test_every_malformed_input_gets_a_specific_vsdrake_error(outcomes):
    results, _ = outcomes
    bad = [(label, kind, detail) for label, kind, detail in results if kind != "vsdrake"]
    assert not bad, "\n".join(f"{kind}: {label}: {detail}" for label, kind, detail in bad)


def test_every_message_is_short_and_says_something(outcomes):
    results, _ = outcomes
    for label, kind, message in results:
        if kind == "vsdrake":
            assert 10 < len(message) <= MAX_MESSAGE, (label, message[:300])
            assert "Traceback" not in message, label


def test_fuzzing_stays_within_the_memory_cap(outcomes):
    _, growth_mb = outcomes
    assert growth_mb < MEMORY_CAP_MB
