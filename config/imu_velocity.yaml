# Parameters of the three nodes (ROS 2 parameter file: node_name: ros__parameters:).
# `imu-velocity run --config config/imu_velocity.yaml` and `imu-velocity compare --config ...`
# read the same sections as `ros2 run imu_velocity <node> --ros-args --params-file ...`.
imu_driver:
  ros__parameters:
    source: sim              # i2c | bag | sim
    frame_id: imu_link
    topic: imu/data_raw
    reliable: false          # sensor-data QoS (best effort) by default
    i2c:
      bus: 1
      address: 0x68
      gyro_range_code: 0     # 0..3 = 250, 500, 1000, 2000 deg/s
      accel_range_code: 0    # 0..3 = 2, 4, 8, 16 g
      dlpf_cfg: 3
      sample_rate_hz: 100.0
      calibrate_on_start: false
      calibration_file: ""
    bag:
      path: ""
      topic: ""
      rate: 1.0
      loop: false
      restamp: true
    sim:
      case: 2
      seed: 1
      rate_hz: 100.0

velocity_estimator:
  ros__parameters:
    frame_id: odom
    child_frame_id: base_link
    publish_tf: true         # odom -> base_link on /tf, base_link -> the IMU frame on /tf_static
    stale_after_s: 1.0       # no IMU input this long: WARN in /diagnostics
    smoothing:
      live: true             # smoothed/path, a segment per stop, from a worker process (the filter once
                             # more per sample: fine at 100 Hz; see bench/live.py at 1 kHz)

integration_comparison:
  ros__parameters:
    triangle_points: 10
    triangle_area: signed
    report_dir: ""           # a report at shutdown / ~/write_report, and live*.csv as the samples come
    report_timeout_s: 8.0    # shutdown waits this long for the report (ros2 launch kills 10 s after SIGINT)
    # the offline kalman of its report runs with these estimator settings (same keys as
    # velocity_estimator's, under estimator.), e.g.
    # estimator:
    #   nhc:
    #     lateral_sigma: 0.3
