filter:
  pose_error_m: 0.1
disturbance:
  pose_bias_m: 0.1
