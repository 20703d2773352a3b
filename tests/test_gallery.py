"""docs/gallery.md shows committed figures: every image it names exists and is a PNG, and every figure is shown."""

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_gallery_images_exist_and_are_all_shown():
    text = (DOCS / "gallery.md").read_text()
    shown = re.findall(r"!\[[^\]]+\]\((gallery/[^)]+)\)", text)
    assert len(shown) >= 10
    for rel in shown:
        path = DOCS / rel
        assert path.is_file(), rel
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", rel
        assert path.stat().st_size > 5_000, rel  # a real figure, not an empty canvas
    on_disk = {f"gallery/{p.name}" for p in (DOCS / "gallery").glob("*.png")}
    assert on_disk == set(shown)
