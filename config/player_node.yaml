# player_node: streams the feedforward on the plant's clock.
player_node:
  ros__parameters:
    use_sim_time: true
    trajectory_file: ''     # '' = the ~/feedforward topic (remap to /solver_node/feedforward)
    rate: 1000.0            # [Hz]; 1 kHz midpoint samples: see stableinv_ros/recording/stream.py
    sample_at: midpoint
    command_topic: ''
    min_subscribers: 1
    autostart: false
    thread_priority: 0      # 0 = ordinary; 1-99 = SCHED_FIFO (opt-in, see README "Reliability")
    executor: events        # 'events' (rclpy EventsExecutor) | 'single_threaded'; README "Executors"
