# Estimator settings for every car drive (one config, not tuned per recording); they are also the
# built-in defaults. Those the README's Robustness section names were chosen leave-one-drive-out over
# the six shared car drives and the robustness suite (make loo); the rest earlier, as the settings
# that missed the fewest issue-4 targets on rtklib_drive0708, wid_trial02 and wid_trial04.
velocity_estimator:
  ros__parameters:
    noise:
      accel_noise_density: 0.005
      gyro_noise_density: 0.0003
      gyro_bias_random_walk: 6.0e-5
    clock:
      enabled: true
      window_s: 0.25
    still:
      window_s: 0.3
      accel_std: 0.17
      gyro_rate: 0.02
      linear_accel: 0.12
      max_speed: 1.0
    zupt:
      enabled: true
    nhc:
      enabled: true
      lateral_sigma: 0.1
      vertical_sigma: 0.1
      period_s: 0.5
      lever_arm_m: 1.0
      mount_tilt_sigma_deg: 2.0
      moving_start_level_tilt_sigma_deg: 15.0
    smoothing:
      nhc_lateral_sigma: 0.2
      nhc_vertical_sigma: 1.0
