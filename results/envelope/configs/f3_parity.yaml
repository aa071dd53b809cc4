disturbance:
  pose_noise_m: 0.05
  command_latency_s: 0.2
  pose_dropout: 0.05
