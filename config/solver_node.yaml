# solver_node: the stable-inversion problem (names, units and ranges: stableinv_ros/params.py).
# ros2 run stableinv_ros solver_node --ros-args --params-file config/solver_node.yaml
solver_node:
  ros__parameters:
    model: ancf             # 'ancf' (the paper's Sec. 4 case) | 'two_arm'
    elements: 4             # ANCF elements of the inverse model
    # -- the arm (ANCF: paper Tab. 3; two-link: Tab. 2). SI units. --------------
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
    # -- the desired output ----------------------------------------------------
    trajectory: rest_to_rest  # 'rest_to_rest' | 'waypoints' | 'samples' (~/desired_output)
    z_start_deg: 0.0        # rest_to_rest: output at t0 [deg]
    z_end_deg: 30.0         # rest_to_rest: output at tf [deg]
    duration: 1.0           # rest_to_rest: tf - t0 [s]
    waypoints_deg: [0.0, 30.0]    # waypoints: outputs [deg], rest to rest through each
    segment_durations: [1.0]      # waypoints: one per segment [s]
    dwell_times: [0.0]            # waypoints: rest at interior waypoints [s] (one = all)
    # -- the boundary value problem ----------------------------------------------
    bc: approx              # 'approx' | 'original'
    pre: -1.0               # pre-actuation [s]; -1 = automatic
    post: -1.0              # post-actuation [s]; -1 = automatic
    step: 0.01              # Simpson step h [s]
    tol: 1.0e-10
    max_iter: 30
    u_max: 0.0              # actuator limit on |u_ffw| [rad/s or N m]; 0 = none
    cache_dir: ''           # '' = ~/.cache/stableinv_ros
    use_cache: true
    keep_memory: true       # a solve's freed memory stays mapped for the next request
