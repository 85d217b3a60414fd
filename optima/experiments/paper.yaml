# The OPTIMA paper's evaluation tables (docs: ../shared/docs/optima-paper.tex), 100 episodes of the best model
# after 24 h of training on 256 CPUs and 4 GPUs. Column names are the experiments' variant names.
# crash_vehicle there is vehicle-steps in contact (MetaDrive's per-step crash flag summed), the unit ours has.
tables:
  II:
    caption: Performance of RL Algorithms
    columns:
      DDPG: {success: 3.31, out_of_road: 26061.2, crash_vehicle: 16542.9, velocity_mean: 1.87, episode_steps: 1000}
      SAC: {success: 10.49, out_of_road: 69.14, crash_vehicle: 171.31, velocity_mean: 0.82, episode_steps: 1000}
      PPO: {success: 40, out_of_road: 14.39, crash_vehicle: 31.43, velocity_mean: 4.11, episode_steps: 478.92}
  III:
    caption: "Experimental Results: Impact of Safe Distance and Right-of-Way Rules"
    columns:
      baseline: {success: 40, out_of_road: 14.39, crash_vehicle: 31.43, velocity_mean: 4.11,
                 velocity_mean_in_conflict_zone: 2.47, acceleration: 0.6, acceleration_in_conflict_zone: 0.43,
                 arrive_steps: 277.96, episode_steps: 478.92, mean_conflict_zone_num: 5.73,
                 max_conflict_zone_num: 12.12, conflict_zone_when_crash: 8.34, front_end_distance: 0.18,
                 limited_lidar: 0.56, limited_lidar_in_conflict_zone: 0.43,
                 front_end_distance_in_conflict_zone: 0.12, pair_distance: 37.76}
      safe_distance: {success: 40, out_of_road: 21.53, crash_vehicle: 14.62, velocity_mean: 3.97,
                      velocity_mean_in_conflict_zone: 3.01, acceleration: 0.55, acceleration_in_conflict_zone: 0.53,
                      arrive_steps: 285.46, episode_steps: 498.19, mean_conflict_zone_num: 4.34,
                      max_conflict_zone_num: 8.72, conflict_zone_when_crash: 5.86, front_end_distance: 0.2,
                      limited_lidar: 0.64, limited_lidar_in_conflict_zone: 0.53,
                      front_end_distance_in_conflict_zone: 0.15, pair_distance: 41.82}
      right-of-way: {success: 40, out_of_road: 13.51, crash_vehicle: 31.77, velocity_mean: 3.9,
                     velocity_mean_in_conflict_zone: 2.23, acceleration: 0.64, acceleration_in_conflict_zone: 0.43,
                     arrive_steps: 295.67, episode_steps: 504.84, mean_conflict_zone_num: 6.4,
                     max_conflict_zone_num: 13.02, conflict_zone_when_crash: 8.9, front_end_distance: 0.17,
                     limited_lidar: 0.55, limited_lidar_in_conflict_zone: 0.41,
                     front_end_distance_in_conflict_zone: 0.11, pair_distance: 36.4}
      safe_distance & right-of-way: {success: 40, out_of_road: 13.48, crash_vehicle: 12.61, velocity_mean: 3.97,
                                     velocity_mean_in_conflict_zone: 3.31, acceleration: 0.59,
                                     acceleration_in_conflict_zone: 0.6, arrive_steps: 283.02,
                                     episode_steps: 491.62, mean_conflict_zone_num: 3.91,
                                     max_conflict_zone_num: 8.2, conflict_zone_when_crash: 5.25,
                                     front_end_distance: 0.2, limited_lidar: 0.67,
                                     limited_lidar_in_conflict_zone: 0.56,
                                     front_end_distance_in_conflict_zone: 0.16, pair_distance: 45.24}
  IV:
    caption: Performance Comparison between CTDE and CTCE Approaches
    columns:
      CTDE: {success: 40, out_of_road: 14.39, crash_vehicle: 31.43, velocity_mean: 4.11,
             velocity_mean_in_conflict_zone: 2.47, acceleration: 0.6, acceleration_in_conflict_zone: 0.43,
             arrive_steps: 277.96, episode_steps: 478.92, mean_conflict_zone_num: 5.73,
             max_conflict_zone_num: 12.12, front_end_distance: 0.18, limited_lidar: 0.56,
             limited_lidar_in_conflict_zone: 0.43, front_end_distance_in_conflict_zone: 0.12, pair_distance: 37.76}
      CTCE: {success: 40, out_of_road: 10.32, crash_vehicle: 28.37, velocity_mean: 3.64,
             velocity_mean_in_conflict_zone: 2.11, acceleration: 0.7, acceleration_in_conflict_zone: 0.49,
             arrive_steps: 313.76, episode_steps: 534.72, mean_conflict_zone_num: 6.33,
             max_conflict_zone_num: 13.2, front_end_distance: 0.18, limited_lidar: 0.55,
             limited_lidar_in_conflict_zone: 0.41, front_end_distance_in_conflict_zone: 0.11, pair_distance: 37.01}
