title: "The throttle as a target speed on the default recipe at 40 vehicles, both arms, 29M samples (PPO-CTDE)"
description: >
  scenario.throttle target_speed (the throttle sets a speed highway-env's controller follows, instead of an
  acceleration) on the default recipe (onset crash penalty; the PID Lagrangian from 20 % of the schedule, its
  limit falling from 1000 to 25 over the next 15 %; 10 cost per exit): on the eight-vehicle proxy it cut the
  baseline arm's contacts from 35.28 to 7.31 crash vehicle-steps (-27.96 [-30.10, -25.09] paired by seed) at
  7.77 of 8 arrivals, and left the safe arm's where they were on average, two seeds of five worse
  (docs/results/throttle-8). The baseline arm at 40 vehicles touches 59-103 while it drives, in slow bumps and
  reversals in the box (docs/safe-policies.md, thirtieth round). Pairs: baseline-limit25 (the same recipe and
  budget with the acceleration throttle) and schedule-29M / limit-25 for the safe arm.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.throttle: target_speed
  run.schedule: 29M
variants:
  baseline_target: {scenario.safe_distance: false, scenario.right_of_way: false, ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0}
  safe_target: {scenario.safe_distance: true, scenario.right_of_way: true, ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0}
