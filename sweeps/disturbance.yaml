# Joint-measurement disturbance d_q (Table 7.1, section 7.2): its magnitude vs settling and error.
#   vsdrake sweep sweeps/disturbance.yaml --out results/disturbance
name: disturbance
scenario: tool-scenario-1
description: >
  d_q = x * direction with x swept: along Table 7.1's d_q = [0.1, 0.5, 0.2, 0.3, -0.1, 0.3] deg
  (x = 0..10 times it) and as an equal step on every joint (x = 0..5 deg), on the tool loop;
  and the equal step on the camera-robot loop (visual-scenario-2's disturbance).
seed: 73
base:
  duration: 2.0
  features: model
metrics:
  - settling_time_s
  - overshoot_pct
  - final_position_error_mm
  - final_orientation_error_deg
  - final_orientation_error_full_deg
  - steady_state_error_x_pct
  - final_feature_error_px
  - stable
  - converged
studies:
  - name: table-7.1-direction
    parameters:
      d_q_deg: {grid: {start: 0, stop: 10, step: 1}, times: [0.1, 0.5, 0.2, 0.3, -0.1, 0.3]}
  - name: equal-step
    parameters:
      d_q_deg: {grid: {start: 0, stop: 5, step: 0.5}, times: [1, 1, 1, 1, 1, 1]}
  - name: visual-equal-step
    scenario: visual-scenario-1
    base: {duration: 3.0}
    metrics: [settling_time_s, overshoot_pct, final_position_error_mm, final_orientation_error_deg,
              final_feature_error_px, stable, converged]
    parameters:
      d_q_deg: {grid: {start: 0, stop: 5, step: 0.5}, times: [1, 1, 1, 1, 1, 1]}
report:
  success:
    - {metric: stable, equals: true}
    - {metric: final_feature_error_px, max: 1.0}
  ranges:
    - {parameter: d_q_deg, nominal: 0.0, title: "disturbance magnitudes with a stable loop and <= 1 px final error"}
  curves:
    - {x: d_q_deg, y: settling_time_s, title: "settling time vs d_q magnitude"}
    - {x: d_q_deg, y: final_position_error_mm, title: "final position error vs d_q magnitude"}
    - {x: d_q_deg, y: final_orientation_error_full_deg, title: "full orientation error (incl. unobservable q6)"}
    - {x: d_q_deg, y: final_feature_error_px}
  columns: [settling_time_s, final_position_error_mm, final_orientation_error_deg, final_feature_error_px]
