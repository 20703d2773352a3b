"""One short recorded run shared by the results-page tests: tool-scenario-1 for 0.3 s with a Meshcat recording."""

import pytest


@pytest.fixture(scope="session")
def recorded_run(tmp_path_factory):
    """The :class:`~vsdrake.scenarios.base.Result` of ``vsdrake.run("tool-scenario-1", duration=0.3, meshcat=...)``
    into a fresh folder (metrics.json, timeseries.csv, plots, recording.html, index.html); ~5 s."""
    from pydrake.geometry import Meshcat

    import vsdrake

    out = tmp_path_factory.mktemp("results-page") / "tool-scenario-1"
    return vsdrake.run("tool-scenario-1", duration=0.3, meshcat=Meshcat(), out=out)
