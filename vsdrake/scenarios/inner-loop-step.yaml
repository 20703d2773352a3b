# Section 5.1 / Fig. 5.2: both robots step from q = 0 to q_R with tau_in = 0.01 s.
name: inner-loop-step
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
