# vsdrake's scenarios: one named entry each, the single source of what `vsdrake list` shows.
#
#   kind:         which Scenario class runs it (vsdrake/scenarios/registry.py, KINDS)
#   description:  one line for `vsdrake list`
#   defaults:     option values of this entry, over the kind's Config defaults (`vsdrake run NAME --set KEY=VALUE`
#                 overrides them; the Config's fields are the valid keys)
#   claims:       checkable claims {metric, op, bound, text, when}: `vsdrake run` prints PASS / FAIL for those whose
#                 `when` equals the options the run set (besides the defaults); no `when`: the default run
#                 source: dissertation (default: the text states it, `text` cites where) or goal (vsdrake's own
#                 goal, e.g. <= 1 mm at the bolt; shown in the headline's "goal" column, never as the text's)
#   dissertation: the dissertation's statements as text, and only those (copied into the run's metrics.json)
#   reconstructions: choices made *to match the text* where the text does not determine them {id, reason, when}
#                 (docs/errata.md id): a run whose options include `when` writes reconstruction: true and the
#                 one-line reason to metrics.json, and the headline marks its row
#
# Equation, table and section numbers are the dissertation's.

inner-loop-step:
  kind: inner-loop
  description: 'section 5.1: both IRB 4600s step to q_R = [30, 60, -45, 15, 45, 90] deg under the feedback-linearised
    Youla inner loop (tau_in = 0.01 s) on the full MultibodyPlant'
  defaults:  # Section 5.1 / Fig. 5.2: both robots step from q = 0 to q_R with tau_in = 0.01 s.
    q_start_deg: [0, 0, 0, 0, 0, 0]
    q_target_deg: [30, 60, -45, 15, 45, 90]
    tau: 0.01
    duration: 0.3
    controller_mass_scale: 1.0      # the controller model's masses relative to the true plant's
    d_q_deg: [0, 0, 0, 0, 0, 0]     # joint-measurement disturbance q_tilde = q + d_q
    integrator: runge_kutta2        # fixed 1 ms steps: 0.3% of the step from the exact T_inner response
    max_step: 0.001
    accuracy: 0.001                 # used by the error-controlled integrators
    feedback_linearization: drake   # C++ InverseDynamics; "python" = the reference LeafSystem
    log_period: 0.001
siso-visual-case1:
  kind: siso-visual
  description: SISO visual loop, phi = 20 deg < alpha/2, no disturbance (Fig. 5.16)
  figure: Fig. 5.16
  defaults:
    phi_deg: 20.0
    d_deg: 0.0
siso-visual-case2:
  kind: siso-visual
  description: SISO visual loop, phi = alpha/2 = 60 deg, no disturbance (Fig. 5.17)
  figure: Fig. 5.17
  defaults:
    phi_deg: 60.0
    d_deg: 0.0
siso-visual-case3:
  kind: siso-visual
  description: SISO visual loop, phi = 20 deg, joint disturbance d = 5 deg (Fig. 5.18)
  figure: Fig. 5.18
  defaults:
    phi_deg: 20.0
    d_deg: 5.0
siso-visual-case4:
  kind: siso-visual
  description: SISO visual loop, phi = 20 deg, large joint disturbance d = -30 deg (Fig. 5.19)
  figure: Fig. 5.19
  defaults:
    phi_deg: 20.0
    d_deg: -30.0
siso-tool-case1:
  kind: siso-tool
  description: SISO tool loop, q_V = -5 deg, d = -10 deg, tool always in view (Fig. 5.20)
  figure: Fig. 5.20
  defaults:
    q_V_bar_deg: -5.0
    d_deg: -10.0
siso-tool-case2:
  kind: siso-tool
  description: 'SISO tool loop, q_V = -65 deg, d = 15 deg, L_VT = 1.0 m (reproduces the text''s view interval 35.21-134.79
    deg): tool starts out of view, estimator + bumpless switch (Fig. 5.21)'
  figure: Fig. 5.21
  defaults:
    q_V_bar_deg: -65.0
    d_deg: 15.0
    L_VT: 1.0
  reconstructions:
    - {id: S4, when: {L_VT: 1.0}, reason: "L_VT = 1.0 m, not the stated 4.2 m: the only length with which eq. 3.187 gives
        the text's view interval 35.21-134.79 deg (L_t/L_VT = 0.135)"}
siso-zeta-opt:
  kind: zeta-opt
  description: 'Fig. 5.23 (section 5.6): zeta_opt of eq. 5.98 against a brute-force search over phi in [1:1:60] deg,
    zeta in [0.1:0.01:1] on the reduced model-linearisation loop (eqs. 5.69-5.70)'
  dissertation:
    zeta_opt: 'eq. (5.98) "seems to be an accurate method to find an estimation of zeta_opt" (Fig. 5.23)'
  claims:
    - {metric: max_abs_difference_no_overshoot, op: "<=", bound: 0.02, text: "eq. 5.98 is accurate (Fig. 5.23)"}  # checked as: within two steps of the 0.01 zeta grid
  reconstructions:
    - {id: L3, when: {overshoot_tol_pct: 0.1}, reason: "the brute force's criterion is not defined in the text: the
        smallest zeta with overshoot <= 0.1 % of phi, the tolerance with which it agrees with eq. 5.98 (0.01 %: 0.90,
        1 %: 0.78 at 20 deg)"}
tool-scenario-1:
  kind: tool
  description: 'Table 7.1 scenario 1 in the reference scene: tool starts in view (q_T_target + [20.0, -10.0, 10.0,
    20.0, 10.0, 20.0] deg), target = the scene''s tool target (tool vertical on the bolt), d_q = [0.1, 0.5, 0.2,
    0.3, -0.1, 0.3] deg, zeta = 1.5, omega_n = 10 rad/s, tau_in = 0.01 s; adaptive SVD/DLS Youla feedback + IK/T_forward
    feedforward on the MultibodyPlant inner loops.'
  dissertation: &tool1_text
    settling_time_s: < 0.3 (section 7.1.1, 'response times under 0.3 seconds')
    overshoot_pct: minimal
  defaults:
    start_offset_deg: [20.0, -10.0, 10.0, 20.0, 10.0, 20.0]
  claims:
    - {metric: settling_time_s, op: "<", bound: 0.3, text: "< 0.3 s (section 7.1.1)"}
    - {metric: final_position_error_mm, op: "<=", bound: 1.0, text: "<= 1 mm at the bolt", source: goal}
    - {metric: final_orientation_error_deg, op: "<=", bound: 0.1, text: "<= 0.1 deg, tool axis", source: goal}
    - {metric: max_position_error_last_0_5_s_mm, op: "<=", bound: 1.0, when: {features: rendered},
       text: "<= 1 mm, held over the last 0.5 s", source: goal}
    - {metric: max_orientation_error_last_0_5_s_deg, op: "<=", bound: 0.1, when: {features: rendered},
       text: "<= 0.1 deg tool axis, held", source: goal}
tool-scenario-2:
  kind: tool
  description: 'Table 7.1 scenario 2 in the reference scene: start at the IK of the printed start pose (q5 ~ 0.01
    deg, markers out of view, estimated features eq. 6.24 until the bumpless switch hands over), no disturbance.'
  dissertation: &tool2_text
    settling_time_s: < 1 (section 7.1.1)
    overshoot_pct: larger in some axes
    switch: bump-less (section 2.1 / Fig. 2.6, 'smoothly toggles between the two feedback loops')
  defaults:
    start_pose: [[0.0, 0.0, 1.0, 1.285], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 1.57], [0.0, 0.0, 0.0, 1.0]]
    d_q_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  claims:
    - {metric: settling_time_s, op: "<", bound: 1.0, text: "< 1 s (section 7.1.1)"}
    - {metric: final_position_error_mm, op: "<=", bound: 1.0, text: "<= 1 mm at the bolt", source: goal}
    - {metric: max_switch_jump_px, op: "<", bound: 1.0e-9, text: "bump-less switch (Fig. 2.6): no step"}
    - {metric: max_position_error_last_0_5_s_mm, op: "<=", bound: 1.0, when: {features: rendered},
       text: "<= 1 mm, held over the last 0.5 s", source: goal}
    - {metric: max_orientation_error_last_0_5_s_deg, op: "<=", bound: 0.1, when: {features: rendered},
       text: "<= 0.1 deg tool axis, held", source: goal}
tool-scenario-3:
  kind: tool
  description: As tool-scenario-2 with the Table 7.1 disturbance d_q = [0.1, 0.5, 0.2, 0.3, -0.1, 0.3] deg.
  dissertation: &tool3_text
    settling_time_s: < 1 (section 7.1.1)
    overshoot_pct: larger in some axes
    switch: bump-less (section 2.1 / Fig. 2.6, 'smoothly toggles between the two feedback loops')
  defaults:
    start_pose: [[0.0, 0.0, 1.0, 1.285], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 1.57], [0.0, 0.0, 0.0, 1.0]]
  claims:
    - {metric: settling_time_s, op: "<", bound: 1.0, text: "< 1 s (section 7.1.1)"}
    - {metric: final_position_error_mm, op: "<=", bound: 1.0, text: "<= 1 mm at the bolt", source: goal}
    - {metric: max_switch_jump_px, op: "<", bound: 1.0e-9, text: "bump-less switch (Fig. 2.6): no step"}
    - {metric: max_position_error_last_0_5_s_mm, op: "<=", bound: 1.0, when: {features: rendered},
       text: "<= 1 mm, held over the last 0.5 s", source: goal}
    - {metric: max_orientation_error_last_0_5_s_deg, op: "<=", bound: 0.1, when: {features: rendered},
       text: "<= 0.1 deg tool axis, held", source: goal}
visual-scenario-1:
  kind: visual
  description: 'Section 7.2 in the reference scene: camera robot starts at q-bar_V + [10, -5, 5, 10, -10, 10] deg
    (R1..R3 in view; Table 7.2''s points are not, docs/errata.md), target q-bar_V, 9x6 adaptive loop, no disturbance;
    option feedforward=False for the feedback-only variant.'
  dissertation: &visual_text
    settling_time_s: < 2 with feedforward, < 3 feedback only (section 7.2)
    final_feature_error_px: 'feedforward+feedback: all nine coordinates matched (no pixel values printed); feedback
      only: R3 unmatched (local minimum, section 7.2.1)'
  defaults:
    q_start_offset_deg: [10.0, -5.0, 5.0, 10.0, -10.0, 10.0]
  claims:
    - {metric: settling_time_s, op: "<", bound: 2.0, text: "< 2 s with feedforward (section 7.2)"}
    - {metric: final_feature_error_px, op: "<=", bound: 0.5, text: "all nine coordinates matched (Figs. 7.6 and 7.8 captions)"}
    - {metric: max_true_feature_error_last_0_5_s_px, op: "<=", bound: 0.5, when: {features: rendered},
       text: "all nine <= 0.5 px, held over the last 0.5 s", source: goal}
    # docs/errata.md X12: the printed result comes back when only R1 and R2 are fed back
    - {metric: final_feature_error_px_R1R2, op: "<=", bound: 0.5, text: "R1, R2 matched (section 7.2.1: six of nine)",
       when: &r1r2_when {feedforward: false, feedback_points: [0, 1],
                         q_start_offset_deg: [-1.5, -5.2, 1.4, 29.7, -3.7, -2.0], duration: 4.0}}
    - {metric: final_feature_error_px_R3, op: ">", bound: 0.5, text: "R3 unmatched (section 7.2.1)", when: *r1r2_when}
  reconstructions: &x12_reconstruction
    - {id: X12, when: {feedback_points: [0, 1]}, reason: "R1/R2-only feedback (not the printed 9x6 law, which has no
        local minimum here) from a hand-picked start, chosen to reproduce section 7.2.1's unmatched R3"}
visual-scenario-2:
  kind: visual
  description: As visual-scenario-1 with a 1 deg step disturbance on every camera-robot joint (Table 7.2).
  dissertation: *visual_text
  defaults:
    q_start_offset_deg: [10.0, -5.0, 5.0, 10.0, -10.0, 10.0]
    d_q_deg: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
  reconstructions: *x12_reconstruction
  claims:
    - {metric: settling_time_s, op: "<", bound: 2.0, text: "< 2 s with feedforward (section 7.2)"}
    - {metric: final_feature_error_px, op: "<=", bound: 0.5, text: "all nine coordinates matched (Figs. 7.6 and 7.8 captions)"}
    - {metric: settling_time_s, op: "<", bound: 3.0, when: {feedforward: false},
       text: "< 3 s feedback only (section 7.2)"}
    - {metric: final_feature_error_px_R3, op: ">", bound: 0.5, when: {feedforward: false},
       text: "R3 unmatched: 'falls into local minima' (section 7.2.1)"}
    - {metric: max_true_feature_error_last_0_5_s_px, op: "<=", bound: 0.5, when: {features: rendered},
       text: "all nine <= 0.5 px, held over the last 0.5 s", source: goal}
tool-scenario-1-printed:
  kind: tool
  description: 'Table 7.1 scenario 1 literally: the dissertation''s geometry (models/scene_printed.yaml), start
    joints [9.09, 10.43, 8.55, 9.70, 8.63, 8.79] deg, target pose [[0,-1,0,-1],[-1,0,0,0.2],[0,0,-1,0.3]], d_q of
    Table 7.1; flags what is out of view (the start is 3.4 m from the camera, beyond Z_max).'
  dissertation: *tool1_text
  defaults:
    scene_file: scene_printed.yaml
    X_TTe_target: [[0.0, -1.0, 0.0, -1.0], [-1.0, 0.0, 0.0, 0.2], [0.0, 0.0, -1.0, 0.3], [0.0, 0.0, 0.0, 1.0]]
    start_deg: [9.09, 10.43, 8.55, 9.70, 8.63, 8.79]
tool-scenario-2-printed:
  kind: tool
  description: 'Table 7.1 scenario 2 literally: start at the IK of the printed start pose (the printed joints have
    q5 = 177.01 deg, outside joint 5''s range: flagged), no disturbance.'
  dissertation: *tool2_text
  defaults:
    scene_file: scene_printed.yaml
    X_TTe_target: [[0.0, -1.0, 0.0, -1.0], [-1.0, 0.0, 0.0, 0.2], [0.0, 0.0, -1.0, 0.3], [0.0, 0.0, 0.0, 1.0]]
    start_pose: [[0.0, 0.0, 1.0, 1.285], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 1.57], [0.0, 0.0, 0.0, 1.0]]
    d_q_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
tool-scenario-3-printed:
  kind: tool
  description: As tool-scenario-2-printed with the Table 7.1 disturbance.
  dissertation: *tool3_text
  defaults:
    scene_file: scene_printed.yaml
    X_TTe_target: [[0.0, -1.0, 0.0, -1.0], [-1.0, 0.0, 0.0, 0.2], [0.0, 0.0, -1.0, 0.3], [0.0, 0.0, 0.0, 1.0]]
    start_pose: [[0.0, 0.0, 1.0, 1.285], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 1.57], [0.0, 0.0, 0.0, 1.0]]
visual-scenario-1-printed:
  kind: visual
  description: 'Table 7.2 scenario 1 literally: Table 7.2''s points and joints (q = 0 -> [0.48, 2.21, 2.05, -82.68,
    9.46, 77.47] deg); the points are never in view, so the pinhole formulas are evaluated through Z < 0 (literal_projection)
    and the controller linearises at the encoder angles; flagged.'
  dissertation: *visual_text
  defaults:
    scene_file: scene_printed.yaml
    literal_projection: true
    estimate: encoders
    require_start_in_view: false
    q_start_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    q_target_deg: [0.48, 2.21, 2.05, -82.68, 9.46, 77.47]
visual-scenario-2-printed:
  kind: visual
  description: Table 7.2 scenario 2 literally ([42.40, 21.20, 4.58, -2.86, 66.46, -42.40] -> [45, 18.59, 4.35, 0,
    67.06, -45] deg, 1 deg step disturbance on every joint), as visual-scenario-1-printed.
  dissertation: *visual_text
  defaults:
    scene_file: scene_printed.yaml
    literal_projection: true
    estimate: encoders
    require_start_in_view: false
    q_start_deg: [42.40, 21.20, 4.58, -2.86, 66.46, -42.40]
    q_target_deg: [45.0, 18.59, 4.35, 0.0, 67.06, -45.0]
    d_q_deg: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
camera-search:
  kind: search
  description: 'chapter 4: energy-bounded camera-location search over the realistic operational space (N from the
    NoiseField with two minima, or from rendered images with --features rendered / --set mode=rendered), with brute-force,
    cheapest-first, greedy and GP-BO baselines'
  reconstructions: &e7_reconstruction
    - {id: E7, reason: "energies x 1.009e-9, the factor that makes Table 4.1's tau_d = 0 move cost the printed 10.895 W s
        (the physical scale allows no move within E_bound = 12 W s; the text never says which tau_d section 4.4 used)"}
full-sequence:
  kind: sequence
  description: 'Figs. 2.2-2.3 end to end: stage 1 camera-location search (simulated robot), stage 2 camera-adjustment
    IBVS from the found pose (re-aimed at the workpiece; rendered images with the found node''s noise, averaged
    over its N pictures), stage 3 tool-scenario-1 from stage 2''s final camera pose; one Meshcat recording and one
    metrics.json per stage'
  reconstructions: *e7_reconstruction
headline:
  kind: headline
  description: 'the README''s main job: tool-scenario-1..3 and visual-scenario-1..2 (+ feedback only) in model mode,
    Meshcat recordings, and a results table next to the dissertation''s claims'
  rows:  # label, scenario, its options; each row is judged on the scenario's claims for those options
    - {label: tool-scenario-1, scenario: tool-scenario-1}
    - {label: tool-scenario-2, scenario: tool-scenario-2}
    - {label: tool-scenario-3, scenario: tool-scenario-3}
    - {label: visual-scenario-1, scenario: visual-scenario-1}
    - {label: visual-scenario-2, scenario: visual-scenario-2}
    - {label: visual-scenario-2 feedback only, scenario: visual-scenario-2, options: {feedforward: false}}
    # the same scenarios through the camera (docs/errata.md V11): rendered HD1080 images at 30 fps, pixel-area
    # integrated marker windows, the sphere fit; checked on the *true* errors held over the last 0.5 s
    - {label: tool-scenario-1 (rendered), scenario: tool-scenario-1, options: {features: rendered}}
    - {label: tool-scenario-2 (rendered), scenario: tool-scenario-2, options: {features: rendered}}
    - {label: tool-scenario-3 (rendered), scenario: tool-scenario-3, options: {features: rendered}}
    - {label: visual-scenario-1 (rendered), scenario: visual-scenario-1, options: {features: rendered}}
    - {label: visual-scenario-2 (rendered), scenario: visual-scenario-2, options: {features: rendered}}
    # docs/errata.md X12: the printed result comes back when only R1 and R2 are fed back
    - {label: visual R1/R2-only feedback, scenario: visual-scenario-1, options: *r1r2_when}
  # the limits study (docs/limits.md): each run with `limits: ideal` and `limits: irb4600`, side by side
  limits_rows:
    - {label: tool-scenario-1, scenario: tool-scenario-1}
    - {label: tool-scenario-2, scenario: tool-scenario-2}
    - {label: tool-scenario-3, scenario: tool-scenario-3}
    - {label: visual-scenario-1, scenario: visual-scenario-1}
    - {label: visual-scenario-2, scenario: visual-scenario-2}
    # stages 2-3 (stage 1's library search driver moves no robot: its saturated energies are camera-search's
    # `limits` metrics)
    - {label: full-sequence, scenario: full-sequence,
       options: {features: model, search_driver: library, duration: 3.0, record: false, plots: false}}
