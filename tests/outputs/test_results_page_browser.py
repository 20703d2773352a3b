"""The results page in a real headless browser: Chromium driven by Selenium (README, "Results page").

Needs Debian's ``chromium`` and ``chromium-driver`` (``.ci/run`` installs them with apt) and ``selenium`` (the
``test`` extra). Without a browser the tests skip, with one line saying so; with ``CI=true`` they fail instead.
Nothing is downloaded: the driver's path is given (so Selenium Manager never runs), and the browser resolves
no host name (``--host-resolver-rules``), so a page that reached for the network would log an error here.

One short recorded run (``recorded_run``, tool-scenario-1 for 0.3 s) and one page load serve every test. The
recording is checked through Meshcat's own viewer object in the iframe: the static page Drake's
``Meshcat.StaticHtml()`` writes defines ``var viewer = new MeshCat.Viewer(...)``; ``viewer.animator`` holds the
recording (three.js ``AnimationAction`` s in ``animator.actions``, ``animator.seek(t)``, ``pause()``, ``play()``)
and ``viewer.scene_tree`` the Meshcat paths (``children[name]``, ``.object`` the three.js ``Object3D``).
"""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from vsdrake.diagrams.scene import build_scene, scene_plant, set_robot_positions

#: Debian's paths first (apt-get install chromium chromium-driver), then whatever is on PATH.
BROWSERS = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome")
DRIVERS = ("/usr/bin/chromedriver", "chromedriver")
TIMEOUT_S = 30
#: The link whose pose is compared, as a Meshcat path (MeshcatVisualizer: /drake/visualizer/<model>/<body>).
LINK = ["drake", "visualizer", "tool_robot", "link6"]
#: Two times of the recording: the start, and a frame after the feedforward's first jump (64 fps: frame 16).
TIMES = (0.0, 0.25)


def _find(candidates) -> str | None:
    for c in candidates:
        path = c if os.path.isabs(c) else shutil.which(c)
        if path and os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    return None


def _unavailable(reason: str):
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{reason}, and CI=true: install them (.ci/run: apt-get install chromium chromium-driver)")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def driver():
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        _unavailable("selenium is not installed (pip install -e '.[test]')")
    browser, chromedriver = _find(BROWSERS), _find(DRIVERS)
    if browser is None or chromedriver is None:
        _unavailable("no Chromium / chromedriver here (apt-get install chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for arg in (
        "--headless=new",
        "--no-sandbox",  # as root
        "--disable-dev-shm-usage",
        "--enable-unsafe-swiftshader",  # WebGL on the CPU
        "--use-angle=swiftshader",
        "--window-size=1280,1024",
        "--host-resolver-rules=MAP * ~NOTFOUND",  # offline: no host name resolves
        "--no-first-run",
        "--disable-background-networking",
    ):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    d = webdriver.Chrome(service=Service(executable_path=chromedriver), options=options)
    try:
        d.set_page_load_timeout(TIMEOUT_S)
        d.set_script_timeout(TIMEOUT_S)
        yield d
    finally:
        d.quit()


@pytest.fixture(scope="module")
def page(driver, recorded_run):
    """The run's index.html loaded from file:// (load event: images and the iframe), the recording ready."""
    from selenium.webdriver.common.by import By

    index = recorded_run.out / "index.html"
    driver.get(index.resolve().as_uri())
    frame = driver.find_element(By.CSS_SELECTOR, "iframe")
    driver.execute_script("arguments[0].scrollIntoView();", frame)  # Chrome pauses offscreen frames' animation
    driver.switch_to.frame(frame)
    try:  # Meshcat decodes the recording asynchronously: wait until its animation is loaded
        ready = driver.execute_async_script(
            """
            const done = arguments[arguments.length - 1], t0 = Date.now();
            (function poll() {
              const a = (typeof viewer !== 'undefined') ? viewer.animator : null;
              if (a && a.actions.length > 0) done(a.actions.length);
              else if (Date.now() - t0 > 20000) done(0);
              else setTimeout(poll, 50);
            })();
            """
        )
    finally:
        driver.switch_to.default_content()
    assert ready, "the recording's animation did not load within 20 s"
    return driver


def _in_recording(driver, script, *args):
    from selenium.webdriver.common.by import By

    driver.switch_to.frame(driver.find_element(By.CSS_SELECTOR, "iframe"))
    try:
        return driver.execute_async_script(script, *args)
    finally:
        driver.switch_to.default_content()


#: Pause, seek to each time, and return the link's pose in the /drake frame (4x4 row-major) at each.
SEEK = """
const [times, path, done] = [arguments[0], arguments[1], arguments[arguments.length - 1]];
function node(p) { let n = viewer.scene_tree; for (const k of p) { n = n.children[k]; if (!n) return null; } return n; }
const a = viewer.animator, root = node(['drake']), link = node(path);
if (!root || !link) { done({error: 'no Meshcat path /' + path.join('/')}); return; }
a.pause();
const poses = times.map(t => {
  a.seek(t);
  root.object.updateMatrixWorld(true);
  const m = root.object.matrixWorld.clone().invert().multiply(link.object.matrixWorld);
  return Array.from(m.transpose().elements);
});
done({duration: a.duration, poses: poses});
"""

#: Play from the start at 1/5 speed and sample the animator's clock (``animator.time``) until it stops by itself:
#: driven by requestAnimationFrame, it runs to the clip's end, pauses and rewinds its actions.
PLAY = """
const done = arguments[arguments.length - 1], a = viewer.animator, t0 = Date.now(), seen = [];
a.mixer.timeScale = 0.2; a.reset(); a.play();
(function poll() {
  seen.push(a.time);
  if (!a.playing || Date.now() - t0 > 15000) {
    a.mixer.timeScale = 1; done({finished: !a.playing, seen: seen, duration: a.duration, wall_s: (Date.now() - t0) / 1000});
  } else setTimeout(poll, 20);
})();
"""


def _recorded_pose(result, t: float) -> np.ndarray:
    """The tool robot's link6 in the world at time t, from the run's logged joint angles on Drake's plant."""
    series = result.series
    q = np.array([np.interp(t, series["t"], series["tool_robot.state"][:, j]) for j in range(6)])
    plant = scene_plant(build_scene(result.config.scene))
    context = plant.CreateDefaultContext()
    set_robot_positions(plant, context, q_T=q)
    body = plant.GetBodyByName(LINK[-1], plant.GetModelInstanceByName(LINK[-2]))
    return plant.EvalBodyPoseInWorld(context, body).GetAsMatrix4()


def _angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


def test_every_image_has_loaded(page, recorded_run):
    images = page.execute_script(
        "return Array.from(document.images).map(i => [i.getAttribute('src'), i.complete && i.naturalWidth > 0]);"
    )
    out = recorded_run.out
    expected = sorted(p.relative_to(out).as_posix() for p in [*out.rglob("*.png"), *out.rglob("*.svg")])
    assert len(images) == len(expected) >= 1
    assert [src for src, loaded in images if not loaded] == []


def test_the_page_and_its_recording_load_only_files_from_the_folder(page, recorded_run):
    """Every request the page and its iframe made (DevTools' network events) is a file of the folder or inline data."""
    events = [json.loads(e["message"])["message"] for e in page.get_log("performance")]
    urls = [e["params"]["request"]["url"] for e in events if e.get("method") == "Network.requestWillBeSent"]
    folder = recorded_run.out.resolve().as_uri() + "/"
    local = {u[len(folder) :] for u in urls if u.startswith(folder)}
    assert {"index.html", "recording.html"} <= local and all((recorded_run.out / f).is_file() for f in local)
    assert [u[:80] for u in urls if not u.startswith((folder, "data:"))] == []


def test_the_recordings_animation_moves_the_robot_as_recorded(page, recorded_run):
    got = _in_recording(page, SEEK, list(TIMES), LINK)
    assert "error" not in got, got["error"]
    assert got["duration"] == pytest.approx(recorded_run.metrics["sim_time_s"], abs=1 / 32)
    shown = [np.array(m, float).reshape(4, 4) for m in got["poses"]]
    # the robot moved between the two times ...
    assert np.linalg.norm(shown[1][:3, 3] - shown[0][:3, 3]) > 0.1
    # ... and at each the page shows the pose the run logged (Drake's plant at the logged joint angles)
    for t, X in zip(TIMES, shown):
        X_ref = _recorded_pose(recorded_run, t)
        assert np.linalg.norm(X[:3, 3] - X_ref[:3, 3]) < 1e-3, (t, X, X_ref)  # 1 mm
        assert _angle(X[:3, :3].T @ X_ref[:3, :3]) < np.deg2rad(0.1), (t, X, X_ref)
    # played, its clock runs through the recording to the end on its own
    played = _in_recording(page, PLAY)
    seen, duration = played["seen"], played["duration"]
    assert played["finished"] and seen[-1] == pytest.approx(duration), played
    assert np.all(np.diff(seen) >= 0) and any(0 < t < duration for t in seen), played  # it ran through the middle


def test_no_console_errors(page):
    """Nothing the page or the recording logged (since the load, all the tests above included) is SEVERE."""
    logs = page.get_log("browser")
    assert [e for e in logs if e.get("level") == "SEVERE"] == []
