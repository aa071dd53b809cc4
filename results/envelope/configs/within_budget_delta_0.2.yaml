filter:
  pose_error_m: 0.2
disturbance:
  pose_bias_m: 0.05
  speed_scale_error: 0.1
  turn_rate_scale_error: 0.1
  command_latency_s: 0.2
  pose_dropout: 0.05
