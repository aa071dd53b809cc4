disturbance:
  pose_bias_m: 0.05
  speed_scale_error: 0.1
  turn_rate_scale_error: 0.1
  command_latency_s: 0.2
