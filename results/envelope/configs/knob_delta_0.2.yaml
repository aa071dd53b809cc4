filter:
  pose_error_m: 0.2
disturbance:
  pose_bias_m: 0.2
