# Parameters of the marsnav_ros nodes (the assignment's values). Pass with
#   --ros-args --params-file config/marsnav.yaml
# Per-run values (world_file, policy, log_path, result_path) come from the launch files.
obstacle_detector:
  ros__parameters:
    boulder_radius_m: 1.0

motion_command:
  ros__parameters:
    filter: deployment          # deployment | policy | none
    gamma: 0.0                  # 0 keeps the filter's own decay rate; otherwise in (0, 1]
    speed_m_s: 0.5              # <= 0.5 m/s
    max_turn_rate_deg_s: 10.0   # <= 10 deg/s
    align_tolerance_deg: 1.0
    boulder_radius_m: 1.0
    target_half_size_m: 1.0
    period_s: 1.0
    stale_cycles: 2

sim:
  ros__parameters:
    backend: physics            # physics (MuJoCo from the SDF, F2) | kinematic (F1)
    period_s: 1.0
    lockstep: true
    lockstep_timeout_s: 2.0
    dropped_wait_s: 0.3
    real_time_factor: 1.0
    max_cycles: 618
    max_missing_commands: 8
    drop_fraction: 0.0
    delay_cycles: 0
    fault_seed: 0
