# The vsdrake reference scene (docs/scene.md): one consistent two-robot cell
# derived from chapter 4's geometry. World frame W = the camera robot's D-H base
# frame V-bar (floor, z up). Lengths in metres.
L_VT: 4.55                     # eq. (3.145): base to base. Chapter 4's L_VT is shoulder to shoulder:
                               # 4.55 - 2 a1 = 4.2 m >= r_Vr + r_Tr = 4.182 m (eq. 4.57)
tool_robot_yaw_deg: 180.0      # tool robot faces the workpiece (eq. 3.145 has 0: q1 at its limit)
L_CE: 0.017                    # eq. (3.120); PC = 17 mm of section 4.3.1
marker_diameter: 0.012         # eq. (4.63), all fiducials
bolt: [2.87, 0.0, 0.0]         # marker M at L_M = 2.87 m, inside eq. (4.70)'s 2.847 .. 2.925 m
bolt_head_height: 0.02
reference_markers:             # R1..R3 (red) 12 mm spheres resting on the floor around the bolt, in V-bar
  - [2.62, -0.25, 0.006]
  - [3.12, -0.25, 0.006]
  - [2.87, 0.30, 0.006]
camera:
  position: [1.6, 0.0, 1.45]   # camera centre C: inside the operational space of sec. 4.3
  look_at: [2.87, 0.0, 0.05]   # optical axis through the bolt
tool:
  length: 0.127                # L_tool = PJ_tool, Table A.1
  markers:                     # I1, I2 (green) in the tool's ee frame: the "constellation" layout, three
    - [-0.04, 0.03, 0.045]     # off-axis markers on radial arms on the camera side of the shaft (J_H rank 6;
    - [0.04, 0.03, 0.115]      # no shaft or arm in front of a marker; docs/errata.md V11). Section 6.1's two
  third_marker: [0.04, 0.03, 0.045]   # on-axis markers are the "dissertation" layout (scene.TOOL_LAYOUTS;
  use_third_marker: true       # [0, 0, 0.0635], [0, 0, 0.115], no I3; rank 5: docs/errata.md M3, V3)
  target_rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]   # [n s a] in V-bar, section 7.1.1: vertical, down
