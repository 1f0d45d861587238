# plant_node: the simulated manipulator; it publishes /clock.
plant_node:
  ros__parameters:
    model: ancf             # 'ancf' (velocity input) | 'two_arm' (torque input)
    elements: 10            # ANCF elements of the plant
    # -- the plant's own arm, independent of the solver's (ANCF: Tab. 3; two-link: Tab. 2)
    length: 1.0             # ANCF beam length [m]
    height: 0.09            # ANCF cross-section in the plane [m] (<= length)
    thickness: 0.09         # ANCF cross-section out of the plane [m]
    youngs_modulus: 1.2e+7  # E [Pa]; G = E/2 (nu = 0)
    density: 910.0          # rho [kg/m^3]
    rayleigh_alpha: 0.0     # mass-proportional damping [1/s]
    rayleigh_beta: 0.0      # stiffness-proportional damping [s]
    tip_mass: 0.0           # payload at the tip [kg]
    tip_inertia: 0.0        # payload inertia about the tip [kg m^2]
    link1_length: 0.5       # two-link: L1 [m]
    link2_length: 0.5       # two-link: L2 [m]
    link1_mass: 0.05        # two-link: m1 [kg]
    link2_mass: 0.05        # two-link: m2 [kg]
    joint_stiffness: 0.5    # two-link: passive spring k [N m/rad]
    joint_damping: 2.5e-5   # two-link: passive damper d [N m s/rad]
    gravity: 0.0            # [m/s^2]; 0 = horizontal plane (the paper's case)
    gravity_angle_deg: -90.0  # direction of gravity in the plane, from x [deg]
    step: 0.001             # plant step = clock period [s]; each command held over it
    substeps: 0             # integrator steps per plant step; 0 = automatic (one 1 ms step here)
    real_time_factor: 1.0   # 0 = as fast as possible
    lockstep: true          # wait for each step's command while a stream runs
    lockstep_timeout: 5.0   # [s] wall time; a longer stall ends the lockstep
    command_topic: ''       # '' = /velocity_controller/commands or /effort_controller/commands
    publish_period: 0.01    # /joint_states and ~/output [s]
    marker_period: 0.05     # ~/beam [s]
    z0_deg: 0.0
    frame_id: world
    thread_priority: 0      # 0 = ordinary; 1-99 = SCHED_FIFO (opt-in, see README "Reliability")
    executor: events        # 'events' (rclpy EventsExecutor) | 'single_threaded'; README "Executors"
