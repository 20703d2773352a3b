# Section 7.2.2 / Figs. 7.9-7.10: robustness of the visual (camera-robot) loop to model errors.
# The true camera robot differs from the controller's model (plant_camera_robot_scale, ...).
#   vsdrake sweep sweeps/robustness-visual.yaml --out results/robustness-visual
name: robustness-visual
scenario: visual-scenario-1
description: >
  Final feature and camera-pose errors of visual-scenario-1 (feedforward + feedback) with the
  true camera robot's L2 / L4 at 50-130 % of nominal, the 2-D grid, mass and rotor-inertia
  errors, a Monte-Carlo band over a random L4 error, and the loop design (zeta, tau_in).
seed: 722
base:
  duration: 3.0
  features: model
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
studies:
  - name: L2
    description: Fig. 7.9-style (L2)
    parameters:
      plant_camera_robot_scale.L2: {grid: {start: 0.5, stop: 1.3, step: 0.1}}
  - name: L4
    description: Fig. 7.10-style (L4)
    parameters:
      plant_camera_robot_scale.L4: {grid: {start: 0.5, stop: 1.3, step: 0.1}}
  - name: L2xL4
    parameters:
      plant_camera_robot_scale.L2: {grid: {start: 0.5, stop: 1.3, step: 0.1}}
      plant_camera_robot_scale.L4: {grid: {start: 0.5, stop: 1.3, step: 0.1}}
  - name: L2-random-L4
    samples: 10
    parameters:
      plant_camera_robot_scale.L2: {grid: {start: 0.5, stop: 1.3, step: 0.1}}
      plant_camera_robot_scale.L4: {uniform: [0.95, 1.05]}
  - name: mass
    parameters:
      plant_mass_scale: {grid: {start: 0.5, stop: 1.5, step: 0.1}}
  - name: rotor-inertia
    parameters:
      plant_rotor_inertia_scale: {grid: {start: 0.5, stop: 1.5, step: 0.1}}
  - name: design
    parameters:
      zeta: [1.0, 1.5, 2.0]
      tau_in: [0.005, 0.01, 0.02]
report:
  # Figs. 7.9-7.10: the steady-state error of v1 (R1) and v3 (R3) in % of the target value, 1 % threshold.
  success:
    - {metric: v1_ss_pct, max: 1.0}
    - {metric: v3_ss_pct, max: 1.0}
    - {metric: stable, equals: true}
  ranges:
    - {parameter: plant_camera_robot_scale.L2, nominal: 1.0, title: "1 % robustness range of L2 (dissertation: 90-110 %)"}
    - {parameter: plant_camera_robot_scale.L4, nominal: 1.0, title: "1 % robustness range of L4 (dissertation: 60-130 %)"}
    - {parameter: plant_mass_scale, nominal: 1.0}
    - {parameter: plant_rotor_inertia_scale, nominal: 1.0}
  curves:
    - {x: plant_camera_robot_scale.L2, y: v1_ss_pct, hline: 1.0, logy: true, study: L2,
       title: "Fig. 7.9: v1 steady-state error (%) vs L2 scale"}
    - {x: plant_camera_robot_scale.L2, y: v3_ss_pct, hline: 1.0, logy: true, study: L2,
       title: "Fig. 7.9: v3 steady-state error (%) vs L2 scale"}
    - {x: plant_camera_robot_scale.L4, y: v1_ss_pct, hline: 1.0, logy: true, study: L4,
       title: "Fig. 7.10: v1 steady-state error (%) vs L4 scale"}
    - {x: plant_camera_robot_scale.L4, y: v3_ss_pct, hline: 1.0, logy: true, study: L4,
       title: "Fig. 7.10: v3 steady-state error (%) vs L4 scale"}
    - {x: plant_camera_robot_scale.L2, y: final_position_error_mm, study: L2}
    - {x: plant_camera_robot_scale.L4, y: final_position_error_mm, study: L4}
    - {x: plant_camera_robot_scale.L2, y: final_feature_error_px, hline: 0.5, logy: true, study: L2-random-L4}
    - {x: plant_camera_robot_scale.L2, y: final_feature_error_px, group: plant_camera_robot_scale.L4, logy: true,
       study: L2xL4}
  tables:
    - {rows: plant_camera_robot_scale.L2, columns: plant_camera_robot_scale.L4, study: L2xL4}
    - {rows: zeta, columns: tau_in, value: settling_time_s, study: design}
  columns: [v1_ss_pct, v3_ss_pct, final_feature_error_px, final_position_error_mm, settling_time_s]
