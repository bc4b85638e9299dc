# Estimator settings for slow wheeled robots (skid steer: more sideways slip, lower speeds).
velocity_estimator:
  ros__parameters:
    still:
      max_speed: 0.5
    nhc:
      enabled: true
      lateral_sigma: 0.3
      vertical_sigma: 0.2
      lever_arm_m: 0.3
      min_speed: 0.1
    smoothing:
      nhc_lateral_sigma: 0.3
    health:
      max_reverse_speed: 2.0   # a skid-steer robot backs up as fast as it drives
