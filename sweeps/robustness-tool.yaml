# Section 7.1.2 / Fig. 7.4: robustness of the tool-manipulation loop to model errors.
# The *true* tool robot (plant, measured features) differs from the controller's model; the
# controller, IK, feature estimate and hbar keep the nominal IRB 4600. Run with
#   vsdrake sweep sweeps/robustness-tool.yaml --out results/robustness-tool
#   vsdrake report results/robustness-tool
# and only some studies with --study L2 --study L4 (docs/sweeps.md).
name: robustness-tool
scenario: tool-scenario-1
description: >
  Steady-state X error (%) of tool-scenario-1 with the true L2 / L4 at 50-130 % of nominal
  (the dissertation's study), the 2-D L2 x L4 grid, link-mass and rotor-inertia errors, a
  Monte-Carlo band over a random L4 error, and the outer-loop design (zeta, tau_in).
seed: 712
base:
  duration: 6.0            # long enough for the error to reach its steady state (section 7.1.2)
  features: model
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
studies:
  - name: L2
    description: Fig. 7.4 (L2), the dissertation's 1-D study
    parameters:
      plant_tool_robot_scale.L2: {grid: {start: 0.5, stop: 1.3, step: 0.1}}
  - name: L4
    description: Fig. 7.4 (L4)
    parameters:
      plant_tool_robot_scale.L4: {grid: {start: 0.5, stop: 1.3, step: 0.1}}
  - name: L2xL4
    description: both lengths wrong at once
    parameters:
      plant_tool_robot_scale.L2: {grid: {start: 0.5, stop: 1.3, step: 0.1}}
      plant_tool_robot_scale.L4: {grid: {start: 0.5, stop: 1.3, step: 0.1}}
  - name: L2-random-L4
    description: L2 grid with a random +-5 % L4 error (spread bands)
    samples: 10
    parameters:
      plant_tool_robot_scale.L2: {grid: {start: 0.5, stop: 1.3, step: 0.1}}
      plant_tool_robot_scale.L4: {uniform: [0.95, 1.05]}
  - name: mass
    description: every link mass of the true robot scaled (the controller's inverse dynamics nominal)
    parameters:
      plant_mass_scale: {grid: {start: 0.5, stop: 1.5, step: 0.1}}
  - name: rotor-inertia
    description: every actuator's rotor inertia of the true robot scaled
    parameters:
      plant_rotor_inertia_scale: {grid: {start: 0.5, stop: 1.5, step: 0.1}}
  - name: design
    description: outer-loop damping and inner-loop time constant at the nominal model
    parameters:
      zeta: [1.0, 1.5, 2.0]
      tau_in: [0.005, 0.01, 0.02]
report:
  success:
    - {metric: steady_state_error_x_pct, max: 1.0}
    - {metric: stable, equals: true}
  ranges:
    - {parameter: plant_tool_robot_scale.L2, nominal: 1.0, title: 1 % robustness range of L2}
    - {parameter: plant_tool_robot_scale.L4, nominal: 1.0, title: 1 % robustness range of L4}
    - {parameter: plant_mass_scale, nominal: 1.0, title: 1 % robustness range of the link masses}
    - {parameter: plant_rotor_inertia_scale, nominal: 1.0, title: 1 % robustness range of the rotor inertias}
  curves:
    - {x: plant_tool_robot_scale.L2, y: steady_state_error_x_pct, hline: 1.0, logy: true, study: L2,
       title: "Fig. 7.4-style: steady-state X error vs L2 scale"}
    - {x: plant_tool_robot_scale.L4, y: steady_state_error_x_pct, hline: 1.0, logy: true, study: L4,
       title: "Fig. 7.4-style: steady-state X error vs L4 scale"}
    - {x: plant_tool_robot_scale.L2, y: steady_state_error_x_pct, hline: 1.0, logy: true, study: L2-random-L4,
       title: "steady-state X error vs L2 scale, L4 ~ U(0.95, 1.05)"}
    - {x: plant_tool_robot_scale.L2, y: steady_state_error_x_pct, group: plant_tool_robot_scale.L4, hline: 1.0,
       logy: true, study: L2xL4, title: "steady-state X error vs L2, one curve per L4"}
    - {x: plant_mass_scale, y: steady_state_error_x_pct, hline: 1.0, study: mass}
    - {x: plant_rotor_inertia_scale, y: steady_state_error_x_pct, hline: 1.0, study: rotor-inertia}
    - {x: plant_tool_robot_scale.L2, y: settling_time_s, study: L2}
  tables:
    - {rows: plant_tool_robot_scale.L2, columns: plant_tool_robot_scale.L4, study: L2xL4,
       title: "success (< 1 % and stable) over L2 x L4"}
    - {rows: zeta, columns: tau_in, value: settling_time_s, study: design, title: "settling time (s): zeta x tau_in"}
  columns: [steady_state_error_x_pct, final_position_error_mm, settling_time_s]
