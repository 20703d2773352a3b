"""The results page ``OUT/index.html`` (vsdrake/scenarios/results_page.py), read as HTML without a browser.

The browser's view of the same page (images decoded, no console error, the recording's animation) is
``test_results_page_browser.py``.
"""

import json
import struct
import zlib
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import pytest

from vsdrake.errors import InvalidArgumentError, InvalidTypeError, VsdrakeError
from vsdrake.scenarios.results_page import write_results_page


class Page(HTMLParser):
    """Every start tag with its attributes, and the page's text."""

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)

    def all(self, tag):
        return [a for t, a in self.tags if t == tag]

    @property
    def body(self) -> str:
        return " ".join(" ".join(self.text).split())


def _png(path: Path) -> None:
    """A valid 2 x 1 RGB PNG."""

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    raw = b"\x00" + b"\xff\x00\x00" * 2
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", 2, 1, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw))
        + chunk(b"IEND", b"")
    )


def _claim(metric, value, op, bound, passed, text, source="dissertation"):
    return {"claim": metric, "text": text, "value": value, "passed": passed, "op": op, "bound": bound, "source": source}


@pytest.fixture
def run_dir(tmp_path):
    """A folder as a tool run leaves it: metrics.json, timeseries.csv, two plots (one in a sub-folder), a recording."""
    out = tmp_path / "run"
    out.mkdir()
    metrics = {
        "settling_time_s": 0.25,
        "final_position_error_mm": 1.5,
        "flags": ["exceeds_joint_speed_limits"],
        "per_axis": {"x": list(range(40))},
        "dissertation_claims": {"settling_time_s": "< 0.3 (section 7.1.1)"},
    }
    (out / "metrics.json").write_text(json.dumps(metrics))
    (out / "timeseries.csv").write_text("t,x\n0,1\n")
    _png(out / "b_tool pose&x.png")
    (out / "sub").mkdir()
    (out / "sub" / "a_joints.svg").write_text('<svg xmlns="http://www.w3.org/2000/svg" width="4" height="4"></svg>')
    (out / "recording.html").write_text("<html></html>")
    claims = [
        _claim("settling_time_s", 0.25, "<", 0.3, True, "< 0.3 s"),
        _claim("final_position_error_mm", 1.5, "<=", 1.0, False, "<= 1 mm", "goal"),
    ]
    return out, metrics, claims


def test_the_page_shows_claims_beside_the_dissertation_plots_recording_and_data_links(run_dir):
    out, metrics, claims = run_dir
    path = write_results_page(out, metrics, claims, name="tool-scenario-1", options={"duration": 0.3})
    assert path == out / "index.html"
    page = Page(path.read_text())
    body = page.body
    assert "tool-scenario-1" in body and "1 of 2 claims pass" in body
    # each claim: verdict, metric, op, bound, measured, its text and the dissertation's statement, in one row
    # (whose claim it is: the dissertation's, or vsdrake's own goal)
    assert "PASS settling_time_s < 0.3 0.25 < 0.3 s (the dissertation) < 0.3 (section 7.1.1)" in body
    assert "FAIL final_position_error_mm <= 1 1.5 <= 1 mm (vsdrake's goal, not the dissertation's)" in body
    # every plot, sorted by relative path, with a relative src that resolves, alt text and a caption
    imgs = page.all("img")
    assert [unquote(i["src"]) for i in imgs] == ["b_tool pose&x.png", "sub/a_joints.svg"]
    assert all((out / unquote(i["src"])).is_file() and i["alt"] for i in imgs)
    assert "b tool pose&x" in body and "sub: a joints" in body
    assert [f["src"] for f in page.all("iframe")] == ["recording.html"]
    hrefs = {unquote(a["href"]) for a in page.all("a")}
    assert {"metrics.json", "timeseries.csv", "recording.html"} <= hrefs
    # options and the metrics beside the dissertation; a long value is folded
    assert "duration 0.3" in body and "exceeds_joint_speed_limits" in body
    assert page.all("details")


def test_the_page_works_offline_inline_css_no_script_relative_links(run_dir):
    out, metrics, claims = run_dir
    page = Page(write_results_page(out, metrics, claims).read_text())
    assert not page.all("script") and not page.all("link")  # no scripts, no stylesheets or fonts from anywhere
    assert len(page.all("style")) == 1
    for tag, attrs in page.tags:
        for key in ("src", "href"):
            if key in attrs:
                value = attrs[key]
                assert "://" not in value and not value.startswith(("/", "data:", "//")), (tag, value)
                assert (out / unquote(value)).exists(), (tag, value)


def test_everything_from_data_is_escaped(tmp_path):
    evil = '<script>alert("x")</script>&"'
    metrics = {evil: evil, "dissertation_claims": {evil: evil}, "dissertation_claim": evil}
    claims = [_claim(evil, evil, "<", 1.0, False, evil)]
    text = write_results_page(tmp_path, metrics, claims, name=evil, options={evil: evil}, description=evil).read_text()
    page = Page(text)
    assert not page.all("script")
    assert "<script>alert" not in text and "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt;&amp;&quot;" in text
    assert evil in page.body  # shown as text


def test_without_claims_or_recording_the_page_says_so(tmp_path):
    (tmp_path / "metrics.json").write_text("{}")
    page = Page(write_results_page(tmp_path, {"stable": True}, []).read_text())
    assert "No claim of the dissertation is recorded for this run's options" in page.body
    assert not page.all("iframe") and not page.all("img")
    assert page.all("title")  # the folder's name stands in for a missing scenario name


def test_bad_input_is_a_vsdrake_error_that_says_what_is_valid(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(InvalidArgumentError, match="is a file; give the run's output directory"):
        write_results_page(tmp_path / "file", {}, [])
    with pytest.raises(InvalidTypeError, match="must be a vsdrake Result or a metrics dict; got list"):
        write_results_page(tmp_path, [1, 2], [])
    with pytest.raises(InvalidArgumentError, match=r"claims\[0\] must be a dict with keys \['claim', 'text'"):
        write_results_page(tmp_path, {}, [{"claim": "x"}])
    with pytest.raises(InvalidTypeError, match="claims must be a list of judged claims"):
        write_results_page(tmp_path, {}, "PASS")
    with pytest.raises(VsdrakeError, match="options must be a dict"):
        write_results_page(tmp_path, {}, [], options=["duration"])
    assert not (tmp_path / "index.html").exists()


def test_the_headline_page_links_each_rows_own_page(tmp_path):
    """The headline's metrics (its ``rows``): the table beside the claims, each row linked to a page of its folder."""
    row_dir = tmp_path / "tool-scenario-1"
    row_dir.mkdir()
    (row_dir / "metrics.json").write_text(json.dumps({"dissertation_claims": {"settling_time_s": "< 0.3 s, 7.1.1"}}))
    _png(row_dir / "tool_pose.png")
    (tmp_path / "limits" / "t1-irb4600").mkdir(parents=True)
    (tmp_path / "limits" / "t1-irb4600" / "metrics.json").write_text("{}")
    (tmp_path / "results.md").write_text("| table |")
    check = {"value": 0.2, "claim": "< 0.3 s", "agrees": True, "op": "<", "bound": 0.3}
    metrics = {
        "rows": [
            {"label": "tool-scenario-1", "out": str(row_dir), "flags": [], "checks": {"settling_time_s": check}},
            {"label": "tool-scenario-3", "error": "RuntimeError: <boom>"},
        ],
        "limits_study": [{"label": "t1", "limits": "irb4600", "time_to_1mm_s": 1.2}],
        "all_agree": False,
    }
    claims = [{"claim": "tool-scenario-1: settling_time_s", "text": "< 0.3 s", "value": 0.2, "passed": True}]
    claims.append({"claim": "tool-scenario-3", "text": "runs", "value": "RuntimeError: <boom>", "passed": False})
    page = Page(write_results_page(tmp_path, metrics, claims, name="headline").read_text())
    body = page.body
    assert "1 of 2 claims pass" in body
    assert "tool-scenario-1 settling_time_s 0.2 < 0.3 < 0.3 s (the dissertation) < 0.3 s, 7.1.1 PASS" in body
    assert "tool-scenario-3 (failed) RuntimeError: <boom> FAIL" in body
    links = {a["href"] for a in page.all("a")}
    assert {"tool-scenario-1/index.html", "limits/t1-irb4600/index.html", "results.md"} <= links
    assert not page.all("img")  # the rows' plots are on the rows' pages
    row = Page((row_dir / "index.html").read_text())
    assert "../index.html" in {a["href"] for a in row.all("a")}
    assert [i["src"] for i in row.all("img")] == ["tool_pose.png"]
    assert "PASS settling_time_s < 0.3 0.2 < 0.3 s (the dissertation) < 0.3 s, 7.1.1" in row.body
    assert "../../index.html" in {
        a["href"] for a in Page((tmp_path / "limits/t1-irb4600/index.html").read_text()).all("a")
    }


def test_vsdrake_run_writes_the_page_of_a_recorded_run(recorded_run):
    """``vsdrake.run`` (run_scenario) wrote index.html over the run's real outputs and said so."""
    out = recorded_run.out
    assert "(open index.html for the results page)" in recorded_run.log and "\n  index.html\n" in recorded_run.log
    page = Page((out / "index.html").read_text())
    plots = sorted(p.relative_to(out).as_posix() for p in [*out.rglob("*.png"), *out.rglob("*.svg")])
    assert plots and [unquote(i["src"]) for i in page.all("img")] == plots
    assert [f["src"] for f in page.all("iframe")] == ["recording.html"] and (out / "recording.html").is_file()
    assert "tool-scenario-1" in page.body and "features model" in page.body
    assert "No claim of the dissertation is recorded" in page.body  # a 0.3 s run: no claim is stated for it
