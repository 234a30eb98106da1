# QoS overrides for `ros2 bag record --qos-profile-overrides-path` so a ros2 bag recording
# subscribes like the project's recorder: reliable, transient-local, deep history.
/clock: {history: keep_last, depth: 1000, reliability: reliable, durability: transient_local}
/joint_states: {history: keep_last, depth: 1000, reliability: reliable, durability: transient_local}
/joint_states/delayed: {history: keep_last, depth: 1000, reliability: reliable, durability: transient_local}
/joint_command: {history: keep_last, depth: 1000, reliability: reliable, durability: transient_local}
/reference: {history: keep_last, depth: 1000, reliability: reliable, durability: transient_local}
/diagnostics: {history: keep_last, depth: 1000, reliability: reliable, durability: transient_local}
