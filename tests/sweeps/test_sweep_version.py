"""The code version that keys the tasks: sources, models, numeric packages; not presentation modules."""

from vsdrake.sweeps import version


def test_code_version_follows_the_sources(tmp_path, monkeypatch):
    pkg = tmp_path / "vsdrake"
    (pkg / "sweeps").mkdir(parents=True)
    models = tmp_path / "models"
    models.mkdir()
    (pkg / "core.py").write_text("x = 1\n")
    (pkg / "sweeps" / "report.py").write_text("plot = 1\n")
    (models / "robot.urdf").write_text("<robot/>")
    monkeypatch.setattr(version, "PACKAGE_DIR", pkg)
    monkeypatch.setattr(version, "MODELS_DIR", models)
    monkeypatch.delenv(version.ENV_OVERRIDE, raising=False)

    def current():
        version.hashed_version.cache_clear()
        return version.code_version()

    try:
        base = current()
        assert base.startswith("0.1.0+") and len(base.split("+")[1]) == 12
        (pkg / "sweeps" / "report.py").write_text("plot = 2\n")  # presentation only
        assert current() == base
        (pkg / "core.py").write_text("x = 2\n")
        changed = current()
        assert changed != base
        (models / "robot.urdf").write_text("<robot name='b'/>")
        assert current() != changed
        assert [label for label, _ in version.source_files()] == ["vsdrake/core.py", "models/robot.urdf"]
        monkeypatch.setenv(version.ENV_OVERRIDE, "release-1.0")
        assert version.code_version() == "release-1.0"
    finally:
        version.hashed_version.cache_clear()
