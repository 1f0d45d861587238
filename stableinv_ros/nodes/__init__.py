"""The ROS 2 nodes: thin shells around the core (no numerics here).

=============  =====================================================================
node           interface
=============  =====================================================================
solver_node    srv ``~/compute`` (std_srvs/Trigger); pub ``~/feedforward``
               (trajectory_msgs/JointTrajectory, latched), ``/diagnostics``;
               parameters: the problem table of ``stableinv_ros.params`` + cache_dir,
               use_cache, keep_memory
plant_node     sub ``/velocity_controller/commands`` (ANCF) or
               ``/effort_controller/commands`` (two-link), std_msgs/Float64MultiArray;
               pub ``/clock``, ``/joint_states``, ``~/output`` (sensor_msgs/JointState,
               z [rad]), ``~/beam`` (visualization_msgs/Marker), ``/diagnostics``;
               srv ``~/reset``
player_node    sub ``~/feedforward`` (remap to ``/solver_node/feedforward``), ``/clock``;
               pub the command topic, ``~/desired_output`` (JointState, z_d [rad]),
               ``/diagnostics``; srv ``~/start``, ``~/stop``
recorder_node  every topic -> one MCAP file (rosbag2 layout); srv ``~/stop``
=============  =====================================================================

``orchestrator.RunClient`` drives one run through these services (the pipeline).
"""
