# The default experiment (scripts/run.sh with no argument): the paper's Fig. 3 case.
# Bahrami & Namvar, Sec. VI: 2-DOF arm, standard (computed-torque) controller, d = 0.1 s.
model: arm2dof
model_params: {}          # overrides of the arm constants, e.g. {m2: 1.1}
rate_hz: 1000.0           # control and measurement rate, Hz
substeps: 1               # RK4 sub-steps per period
duration: 10.0            # simulated time, s
initial_position: [0.0, 0.0]   # q(0), rad (paper: q(0) = 0)
initial_velocity: [0.0, 0.0]   # qd(0), rad/s
effort_limit: [50.0, 50.0]     # N m per joint
delay: 0.1                # measurement delay d, s
controller: computed_torque
controller_params:
  kp: [16.0, 16.0]        # 1/s^2 (wn = 4 rad/s, critically damped)
  kd: [8.0, 8.0]          # 1/s
  reference: bahrami      # q_r(t) = [sin t, cos 2t] rad
  reference_time: now     # standard controller: compares q(t - d) with q_r(t)
