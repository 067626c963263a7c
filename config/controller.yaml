# Parameters of the controller node (ros2 run flexgripper controller_node --ros-args
# --params-file config/controller.yaml); the standalone runner reads the same file.
/**/gripper_controller:
  ros__parameters:
    tf_file: ""                   # empty: the installed config/identified_tf.yaml
    mechanism: ""                 # empty: the installed config/gripper.yaml
    control_rate: 1000.0          # [Hz]; the design's sampling rate
    feedback: point_c_measured    # what the loop closes on: the sensor (point_c_measured) or the truth (point_c)
    estimator: none               # none: the measurement as it is; kalman: a Kalman filter of point C from the identified model
    measurement_noise: 0.0        # estimator: RMS of a reading [m]; 0: the mechanism's displacement sensor's
    estimator_disturbance: 1.0e-5 # estimator: force disturbance it allows for [N/sqrt(s)]
    hysteresis_compensation: inverse  # a piezo stack (voltage_command): the inverse of its PI model from the mechanism file, or none
    trigger: point_c              # point_c: a step per device sample (publish_rate = control_rate); timer
    settling_time: 0.01           # 2 % settling the nominal step is designed for [s]
    reference_time: 0.0           # shaped setpoint move [s]; 0: 80 % of settling_time
    feedforward_gain: 1.0         # < 1: slower nominal, less overshoot on a softer device
    loop_delay: 0.0               # [s] the longest sample-to-command delay the feedback stays stable for; 0: lockstep and the in-process run (the launch file sets it in real time)
    design: robust                # robust | pid (the plain baseline)
    yield_fraction: 0.8           # refuse setpoints needing more of the yield force [-]
    initial_setpoint: 0.0         # [m]
    diagnostics_rate: 1.0         # [Hz]
