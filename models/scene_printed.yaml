# The dissertation's own chapter-7 geometry, as literally as the models allow (docs/errata.md X17).
# NOT a consistent cell (shared ERRATA): Table 7.2's reference points are never in view, Table 7.1's
# scenario-1 start is 4 m from the camera. Used only by the *-printed scenarios, with flags.
L_VT: 4.2                      # eq. (3.145) as printed: base to base, no rotation
tool_robot_yaw_deg: 0.0
L_CE: 0.017
marker_diameter: 0.012
bolt: [3.2, 0.2, 0.0]          # under Table 7.1's target [-1, 0.2, 0.3] (tool-robot base frame)
bolt_head_height: 0.02
reference_markers:             # Table 7.2 / section 7.2.1's virtual points, in V-bar
  - [-0.5, 0.0, 0.0]
  - [0.0, 0.0, 0.5]
  - [2.0, -2.0, 0.0]
camera:                        # not given for the tool scenarios: the reference camera centre,
  position: [1.6, 0.0, 1.45]   # aimed at Table 7.1's target
  look_at: [3.2, 0.2, 0.3]
tool:
  length: 0.127
  markers:                     # section 6.1: I1 on the flange, I2 at L_tool / 2
    - [0.0, 0.0, 0.0]
    - [0.0, 0.0, 0.0635]
  third_marker: [0.04, 0.0, 0.0635]
  use_third_marker: false
  target_rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]
