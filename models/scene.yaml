# The vsdrake reference scene (docs/scene.md): one consistent two-robot cell
# derived from chapter 4's geometry. World frame W = the camera robot's D-H base
# frame V-bar (floor, z up). Lengths in metres.
L_VT: 4.2                      # eq. (3.145), >= r_Vr + r_Tr = 4.182 m (eq. 4.57)
L_CE: 0.017                    # eq. (3.120); PC = 17 mm of section 4.3.1
marker_diameter: 0.012         # eq. (4.63), all fiducials
bolt: [2.83, 0.0, 0.0]         # marker M at L_M = 2.83 m (eq. 4.71) on the floor plate
bolt_head_height: 0.02
reference_markers:             # R1..R3 (red), on the plate around the bolt, in V-bar
  - [2.73, -0.10, 0.001]
  - [2.93, -0.10, 0.001]
  - [2.83, 0.12, 0.001]
camera:
  position: [1.6, 0.0, 1.45]   # camera centre C: inside the operational space of sec. 4.3
  look_at: [2.83, 0.0, 0.05]   # optical axis through the bolt
tool:
  length: 0.127                # L_tool = PJ_tool, Table A.1
  markers:                     # I1, I2 (green) in the tool's ee frame, section 6.1
    - [0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0635]
  third_marker: [0.04, 0.0, 0.0635]   # optional off-axis I3 (docs/errata.md: observability)
  use_third_marker: false
  target_rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]   # [n s a] of section 7.1.1: vertical, down
