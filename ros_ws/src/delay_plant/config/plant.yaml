# Parameters of the plant node for the default experiment (use with --params-file).
/**:
  ros__parameters:
    model: arm2dof
    mode: lockstep
    rate_hz: 1000.0
    substeps: 1
    duration: 10.0
    initial_position: [0.0, 0.0]
    initial_velocity: [0.0, 0.0]
    effort_limit: [50.0, 50.0]
    command_timeout: 10.0
    min_state_subscribers: 1
    min_clock_subscribers: 1
