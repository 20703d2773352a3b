# Chapter 4, Tables 4.2-4.3: sensitivity of the camera-location search to K_est (eq. 4.1) and
# K_sd (eqs. 4.11-4.16), as success rates over seeded random noise fields (fast mode).
#   vsdrake sweep sweeps/search-sensitivity.yaml --out results/search-sensitivity
name: search-sensitivity
scenario: camera-search
description: >
  Success rate (reached the global minimum of N), iterations and Avg_Dis_new over 20 seeded
  random noise fields per cell, E_bound = 20 W s, E_T = 2 W s (as notebooks/06), plus the
  energy threshold E_T and the target sigma.
seed: 42
common_random_numbers: true   # every cell sees the same 20 fields (the tables compare like with like)
samples: 20                   # 20 seeds per cell, derived from `seed` and the sample index
base:
  field: random
  energy_bound: 20.0
  energy_threshold: 2.0
  k_est: 5.0
  k_sd: 50.0
metrics:
  - reached_global_minimum
  - iterations
  - avg_dis_new_m
  - energy_used_ws
  - final_pictures_needed
  - global_min_pictures_needed
  - baselines.brute_force.reached_global_minimum
  - baselines.greedy_nearest_best.reached_global_minimum
studies:
  - name: K_est
    description: Table 4.2 (K_sd = 50)
    parameters:
      k_est: [90, 70, 50, 30, 10, 5, 1]
  - name: K_sd
    description: Table 4.3 (K_est = 5)
    parameters:
      k_sd: [90, 70, 50, 30, 10, 5, 1]
  - name: K_est-x-K_sd
    description: both at once
    parameters:
      k_est: [50, 10, 5, 1]
      k_sd: [90, 50, 10, 1]
  - name: E_T
    description: the energy threshold of eqs. 4.7-4.10
    parameters:
      energy_threshold: [0.0, 0.5, 1.0, 2.0, 5.0, 12.0]
  - name: sigma-target
    description: the target noise level sigma* (N = ceil((sigma / sigma*)^2))
    parameters:
      sigma_target: [0.5, 1.0, 2.0, 4.0]
report:
  success:
    - {metric: reached_global_minimum, equals: true}
  tables:
    - {rows: k_est, study: K_est, title: "Table 4.2: sensitivity to K_est (K_sd = 50)"}
    - {rows: k_sd, study: K_sd, title: "Table 4.3: sensitivity to K_sd (K_est = 5)"}
    - {rows: k_est, columns: k_sd, study: K_est-x-K_sd, title: "success rate, K_est x K_sd"}
    - {rows: energy_threshold, study: E_T, title: "sensitivity to E_T"}
    - {rows: sigma_target, study: sigma-target}
  curves:
    - {x: k_est, y: iterations, study: K_est}
    - {x: k_sd, y: iterations, study: K_sd}
    - {x: energy_threshold, y: energy_used_ws, study: E_T}
  columns: [iterations, avg_dis_new_m, energy_used_ws, baselines.brute_force.reached_global_minimum]
