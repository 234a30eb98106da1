# Parameters of the controller node for the default experiment (use with --params-file).
/**:
  ros__parameters:
    controller: computed_torque
    model: arm2dof
    mode: lockstep
    kp: [16.0, 16.0]
    kd: [8.0, 8.0]
    reference: bahrami
    reference_time: now
