"""The camera-search scenario function and its baselines."""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.config import ConfigError
from vsdrake.scenarios.registry import descriptions
from vsdrake.scenarios.search import run

KEYS = (
    "reached_global_minimum",
    "iterations",
    "energy_used_ws",
    "energy_bound_ws",
    "final_pictures_needed",
    "global_min_pictures_needed",
    "avg_dis_new_m",
)


def test_camera_search_metrics(tmp_path):
    assert "camera-search" in descriptions()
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
    cf, gp = m["baselines"]["cheapest_first"], m["baselines"]["gp_lcb"]
    # measured: the bounded sweep finds it for 5.4 W s (364 nodes), GP-LCB for 12.0 W s (29 nodes)
    assert cf["reached_global_minimum"] and cf["energy_used_ws"] < m["energy_used_ws"]
    assert gp["reached_global_minimum"] and gp["within_energy_bound"]
    assert m["mode"] == "fast" and m["outcome"] == "global"


def test_camera_search_bad_options():
    with pytest.raises(ConfigError, match="available"):
        run("camera-serch")
    with pytest.raises(ConfigError, match="duration"):
        run("camera-search", duration=3.0)
    with pytest.raises(ValueError, match="E_bound"):
        run("camera-search", energy_bound=-1.0)
    with pytest.raises(ValueError, match="K_est"):
        run("camera-search", k_est=0.0)
    with pytest.raises(ValueError, match="sigma_target"):
        run("camera-search", sigma_target=0.0)


def test_camera_search_rendered_through_the_cli(tmp_path):
    from vsdrake.cli import main

    out = tmp_path / "rendered"
    assert (
        main(
            [
                "run",
                "camera-search",
                "--features",
                "rendered",
                "--out",
                str(out),
                "--set",
                "resolution=0.05",
                "--set",
                "camera_width=320",
                "--set",
                "baselines=false",
            ]
        )
        == 0
    )
    m = json.loads((out / "metrics.json").read_text())
    for k in KEYS:
        assert k in m
    assert m["mode"] == "rendered" and m["rendered"]["camera_px"] == [320, 180]
    # rendered N within the stated tolerance of the field's N at every explored node (tests/search/test_environment.py)
    # (1 + 4 % of N, with N <= 144 in this field); the estimator's bias is negative (errata S-R1)
    diff = np.array(m["rendered"]["pictures_needed_rendered_minus_field"])
    assert np.abs(diff).max() <= 1 + 0.04 * 144 and m["rendered"]["mean_relative_difference"] < 0
    assert m["energy_used_ws"] <= m["energy_bound_ws"]
    # measured: ends at the global minimum of the 50 mm grid (field N = 17)
    assert m["reached_global_minimum"] and m["final_pictures_needed_field"] == m["global_min_pictures_needed"] == 17


def test_mode_and_features_options():
    with pytest.raises(ConfigError, match="features='rendered' means mode='rendered', but mode='fast'"):
        run("camera-search", features="rendered", mode="fast")
    with pytest.raises(ConfigError, match=r"mode must be one of \['fast', 'rendered'\]"):
        run("camera-search", mode="slow")
    with pytest.raises(ConfigError, match=r"driver must be one of \['library', 'diagram'\]"):
        run("camera-search", driver="robot")
    with pytest.raises(ConfigError, match="camera_width must be a multiple of 16"):
        run("camera-search", mode="rendered", camera_width=500)
    with pytest.raises(ConfigError, match=r"field must be one of"):
        run("camera-search", field="flat")


def test_locate_camera_returns_a_consistent_pose():
    from vsdrake.kinematics import forward_kinematics
    from vsdrake.scenarios.camera_location import locate_camera
    from vsdrake.search.space import R_VC_DOWN

    loc = locate_camera(energy_threshold=1.0)
    assert loc.reached_global_minimum and loc.pictures_needed == loc.global_min_pictures_needed == 10
    assert_allclose(loc.p_VC, loc.problem.nodes[loc.node], atol=0)
    assert_allclose(forward_kinematics(loc.q_V), loc.X_VE, atol=1e-9)  # q_V puts the ee at X_VE
    X_EC = np.eye(4)
    X_EC[2, 3] = 0.017  # eq. (3.120), L_CE = PC = 17 mm
    assert_allclose(loc.X_VE @ X_EC, loc.X_VC, atol=1e-9)
    assert_allclose(loc.X_VC[:3, :3], R_VC_DOWN, atol=0)
    assert loc.sigma == pytest.approx(loc.problem.field.sigma(loc.p_VC), rel=1e-12)
    assert 9 < loc.sigma**2 <= 10  # N = ceil(sigma^2 / sigma_target^2) = 10
    with pytest.raises(ConfigError, match="meshcat needs driver='diagram'"):
        locate_camera(meshcat=object())
