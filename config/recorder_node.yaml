# recorder_node: every topic of the run into one MCAP file (rosbag2 layout).
recorder_node:
  ros__parameters:
    use_sim_time: true
    output: out/run.mcap
    topics: ['']            # [''] = all topics
    exclude: ['/rosout', '/parameter_events']
    discovery_period: 0.2
    flush_period: 0.5
    chunk_size: 262144
    qos_depth: 0            # 0 = KEEP_ALL: a recorder that lags queues instead of dropping
    thread_priority: 0      # ordinary: a real-time recorder delayed the stream (benchmarks/stream.py)
