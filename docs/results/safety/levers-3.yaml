title: "Safety levers, third round: no reverse gear (PPO-CTDE)"
description: >
  Screened out on seed 0 (both stood still: 0 of 40 arrivals; the third variant was stopped). min_speed 0: the throttle brakes to a stop and no further (MetaDrive's default, enable_reverse false); 46 of
  the baseline's 117 approach exits (seed 0, 4M) were reversing. norev: the baseline reward; onset_norev: the
  onset crash penalty; onset_sd_row_norev: onset with safe distance and right-of-way.
budget: 4M
set:
  algo.name: ppo
  algo.policy: ctde
  ppo.constraint: "off"
  scenario.min_speed: 0.0
variants:
  norev: {}
  onset_norev: {scenario.crash_penalty_unit: onset}
  onset_sd_row_norev: {scenario.crash_penalty_unit: onset, scenario.safe_distance: true, scenario.right_of_way: true}
