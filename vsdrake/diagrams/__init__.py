"""Diagram builders: the cell (scene) now; the chapter-2 loops later."""

from vsdrake.diagrams.scene import (  # noqa: F401
    CellHandles,
    add_cell,
    build_scene,
    scene_plant,
    set_robot_positions,
    set_scene_positions,
)
