# Parameters of the simulation node (ros2 run flexgripper sim_node --ros-args --params-file
# config/sim.yaml); the standalone runner reads the same file. Units in the descriptions
# (ros2 param describe /gripper/gripper_sim <name>).
/**/gripper_sim:
  ros__parameters:
    mechanism: ""                 # empty: the installed config/gripper.yaml
    publish_rate: 1000.0          # joint_states, point_c and simulation steps [Hz]
    marker_rate: 20.0             # deformed mechanism for RViz/Foxglove [Hz]; 0 disables
    diagnostics_rate: 1.0         # [Hz]
    marker_exaggeration: 50.0     # displacement scale of the markers [-]
    real_time_factor: 1.0         # simulated s per wall-clock s; != 1 publishes /clock
    step_mode: elapsed            # elapsed: keep to the clock; fixed: one period per tick; lockstep: a period per answered command (the launch file's default)
    lockstep_timeout: 1.0         # lockstep: wall seconds to wait for a command before stepping with the held one [s]
    realtime_priority: 0          # 1..99: the tick thread SCHED_FIFO (elapsed, fixed; Linux, needs the right)
    max_frequency: 20000.0        # modes above enter through the static correction [Hz]
    full_model: false             # integrate every mode
    frame_id: gripper_base
    sensors: modelled             # point_c_measured, strain through the mechanism's sensors; ideal: the truth
    noise_seed: 0                 # the sensors' noise and the floor's: one seed, one run
    floor: none                   # the base's vibration: none | VC-A .. VC-E | office | workshop | a CSV of t, ax, ay [m/s^2]
    temperature_step: 0.0         # [K] a thermal drift toward a new temperature (0: none)
    temperature_time_constant: 600.0  # [s] how fast
