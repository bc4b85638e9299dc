# Estimator settings for cars (every car drive uses these; chosen once, not per recording).
velocity_estimator:
  ros__parameters:
    method: strapdown
    still:
      window_s: 0.3
      accel_std: 0.17
      gyro_rate: 0.02
      linear_accel: 0.12
      max_speed: 3.0
    zupt:
      enabled: true
    nhc:
      enabled: true
      lateral_sigma: 0.1
      vertical_sigma: 0.1
      lever_arm_m: 1.0
