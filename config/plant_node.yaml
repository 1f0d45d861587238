# plant_node: the simulated manipulator; it publishes /clock.
plant_node:
  ros__parameters:
    model: ancf             # 'ancf' (velocity input) | 'two_arm' (torque input)
    elements: 10            # ANCF elements of the plant
    step: 0.001             # plant step = clock period [s]; each command held over it
    substeps: 4             # integrator steps per plant step
    real_time_factor: 1.0   # 0 = as fast as possible
    lockstep: true          # wait for each step's command while a stream runs
    lockstep_timeout: 1.0   # [s] wall time; a longer stall ends the lockstep
    command_topic: ''       # '' = /velocity_controller/commands or /effort_controller/commands
    publish_period: 0.01    # /joint_states and ~/output [s]
    marker_period: 0.05     # ~/beam [s]
    z0_deg: 0.0
    frame_id: world
    thread_priority: 0      # 0 = ordinary; 1-99 = SCHED_FIFO (opt-in, see README "Reliability")
