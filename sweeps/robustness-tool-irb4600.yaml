# Fig. 7.4 with real limits: tool-scenario-1's L2 / L4 robustness ranges with `limits: irb4600`
# (docs/limits.md). Beside sweeps/robustness-tool.yaml (the ideal actuators):
#   vsdrake sweep sweeps/robustness-tool-irb4600.yaml --out results/robustness-tool-irb4600
#   vsdrake report results/robustness-tool-irb4600
name: robustness-tool-irb4600
scenario: tool-scenario-1
description: 'Fig. 7.4''s L2 / L4 robustness ranges of tool-scenario-1 recomputed with real actuator limits (limits:
  irb4600, docs/limits.md): planned feedforward move, saturating drives, conditioned controllers.'
seed: 1712
base:
  duration: 6.0
  features: model
  limits: irb4600
metrics:
- steady_state_error_x_pct
- final_position_error_mm
- final_orientation_error_deg
- final_feature_error_px
- settling_time_s
- overshoot_pct
- features_out_of_view_s
- stable
- converged
- time_to_1mm_s
- time_to_0_5px_s
- peak_torque_fraction
- peak_speed_fraction
- energy_j
studies:
- name: L2
  description: Fig. 7.4 (L2), the dissertation's 1-D study
  parameters:
    plant_tool_robot_scale.L2:
      grid:
        start: 0.5
        stop: 1.3
        step: 0.1
- name: L4
  description: Fig. 7.4 (L4)
  parameters:
    plant_tool_robot_scale.L4:
      grid:
        start: 0.5
        stop: 1.3
        step: 0.1
report:
  success:
  - metric: steady_state_error_x_pct
    max: 1.0
  - metric: stable
    equals: true
  ranges:
  - parameter: plant_tool_robot_scale.L2
    nominal: 1.0
    title: 1 % robustness range of L2
  - parameter: plant_tool_robot_scale.L4
    nominal: 1.0
    title: 1 % robustness range of L4
  curves:
  - x: plant_tool_robot_scale.L2
    y: steady_state_error_x_pct
    hline: 1.0
    logy: true
    study: L2
    title: 'Fig. 7.4-style: steady-state X error vs L2 scale'
  - x: plant_tool_robot_scale.L4
    y: steady_state_error_x_pct
    hline: 1.0
    logy: true
    study: L4
    title: 'Fig. 7.4-style: steady-state X error vs L4 scale'
  - x: plant_tool_robot_scale.L2
    y: settling_time_s
    study: L2
  columns:
  - steady_state_error_x_pct
  - final_position_error_mm
  - settling_time_s
