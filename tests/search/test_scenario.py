"""The camera-search scenario function and its baselines."""

import json

import pytest

from vsdrake.config import ConfigError
from vsdrake.scenarios.search import SEARCH_SCENARIOS, run

KEYS = ("reached_global_minimum", "iterations", "energy_used_ws", "energy_bound_ws", "final_pictures_needed",
        "global_min_pictures_needed", "avg_dis_new_m")


def test_camera_search_metrics(tmp_path):
    assert "camera-search" in SEARCH_SCENARIOS
    m = run("camera-search", out=tmp_path, energy_threshold=1.0)
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    for k in KEYS:
        assert k in m and k in on_disk
    # measured: the global minimum (N = 10) in 34 moves for 11.995 of 12 W s
    assert m["reached_global_minimum"] and m["final_pictures_needed"] == m["global_min_pictures_needed"] == 10
    assert m["energy_used_ws"] <= m["energy_bound_ws"]
    bf, gr = m["baselines"]["brute_force"], m["baselines"]["greedy_nearest_best"]
    assert bf["reached_global_minimum"] and bf["energy_used_ws"] > 50 * m["energy_used_ws"]  # ~1103 W s
    assert not gr["reached_global_minimum"]  # greedy stays near the start's local basin (N = 44)


def test_camera_search_bad_options():
    with pytest.raises(ConfigError, match="valid names"):
        run("camera-serch")
    with pytest.raises(ConfigError, match="duration"):
        run("camera-search", duration=3.0)
    with pytest.raises(ValueError, match="E_bound"):
        run("camera-search", energy_bound=-1.0)
    with pytest.raises(ValueError, match="K_est"):
        run("camera-search", k_est=0.0)
    with pytest.raises(ValueError, match="sigma_target"):
        run("camera-search", sigma_target=0.0)
