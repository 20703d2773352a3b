# Figs. 7.9-7.10 with real limits: visual-scenario-1's L2 / L4 robustness ranges with `limits: irb4600`
# (docs/limits.md). Beside sweeps/robustness-visual.yaml (the ideal actuators):
#   vsdrake sweep sweeps/robustness-visual-irb4600.yaml --out results/robustness-visual-irb4600
#   vsdrake report results/robustness-visual-irb4600
name: robustness-visual-irb4600
scenario: visual-scenario-1
description: 'Figs. 7.9-7.10''s L2 / L4 robustness ranges of visual-scenario-1 recomputed with real actuator limits
  (limits: irb4600, docs/limits.md): planned feedforward move, saturating drives, conditioned controllers.'
seed: 1722
base:
  duration: 3.0
  features: model
  limits: irb4600
metrics:
- v1_ss_pct
- v3_ss_pct
- final_feature_error_px
- final_position_error_mm
- final_orientation_error_deg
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
  description: Fig. 7.9-style (L2)
  parameters:
    plant_camera_robot_scale.L2:
      grid:
        start: 0.5
        stop: 1.3
        step: 0.1
- name: L4
  description: Fig. 7.10-style (L4)
  parameters:
    plant_camera_robot_scale.L4:
      grid:
        start: 0.5
        stop: 1.3
        step: 0.1
report:
  success:
  - metric: v1_ss_pct
    max: 1.0
  - metric: v3_ss_pct
    max: 1.0
  - metric: stable
    equals: true
  ranges:
  - parameter: plant_camera_robot_scale.L2
    nominal: 1.0
    title: '1 % robustness range of L2 (dissertation: 90-110 %)'
  - parameter: plant_camera_robot_scale.L4
    nominal: 1.0
    title: '1 % robustness range of L4 (dissertation: 60-130 %)'
  curves:
  - x: plant_camera_robot_scale.L2
    y: v1_ss_pct
    hline: 1.0
    logy: true
    study: L2
    title: 'Fig. 7.9: v1 steady-state error (%) vs L2 scale'
  - x: plant_camera_robot_scale.L2
    y: v3_ss_pct
    hline: 1.0
    logy: true
    study: L2
    title: 'Fig. 7.9: v3 steady-state error (%) vs L2 scale'
  - x: plant_camera_robot_scale.L4
    y: v1_ss_pct
    hline: 1.0
    logy: true
    study: L4
    title: 'Fig. 7.10: v1 steady-state error (%) vs L4 scale'
  - x: plant_camera_robot_scale.L4
    y: v3_ss_pct
    hline: 1.0
    logy: true
    study: L4
    title: 'Fig. 7.10: v3 steady-state error (%) vs L4 scale'
  - x: plant_camera_robot_scale.L2
    y: final_position_error_mm
    study: L2
  - x: plant_camera_robot_scale.L4
    y: final_position_error_mm
    study: L4
  columns:
  - v1_ss_pct
  - v3_ss_pct
  - final_feature_error_px
  - final_position_error_mm
  - settling_time_s
