# solver_node: the stable-inversion problem (names, units and ranges: stableinv_ros/params.py).
# ros2 run stableinv_ros solver_node --ros-args --params-file config/solver_node.yaml
solver_node:
  ros__parameters:
    model: ancf             # 'ancf' (the paper's Sec. 4 case) | 'two_arm'
    elements: 4             # ANCF elements of the inverse model
    z_start_deg: 0.0        # output at t0 [deg]
    z_end_deg: 30.0         # output at tf [deg]
    duration: 1.0           # tf - t0 [s]
    bc: approx              # 'approx' | 'original'
    pre: -1.0               # pre-actuation [s]; -1 = automatic
    post: -1.0              # post-actuation [s]; -1 = automatic
    step: 0.01              # Simpson step h [s]
    tol: 1.0e-10
    max_iter: 30
    u_max: 0.0              # actuator limit on |u_ffw| [rad/s or N m]; 0 = none
    cache_dir: ''           # '' = ~/.cache/stableinv_ros
    use_cache: true
