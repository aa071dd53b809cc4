filter:
  pose_error_m: 0.05
disturbance:
  pose_bias_m: 0.05
