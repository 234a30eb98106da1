# Parameters of the relay node for the default experiment (use with --params-file).
/**:
  ros__parameters:
    input_topic: /joint_states
    output_topic: /joint_states/delayed
    message_type: sensor_msgs/msg/JointState
    delay: 0.1
    mode: lockstep
