title: "The default recipe at 60M samples, schedules held at 29M, with a constraint on lateness (PPO-CTDE, 40 vehicles)"
description: >
  schedule-29M.yaml's delay20_limit25 with ppo.travel_limit 350: seed 0 of schedule-29M left 1.26 vehicles a
  scene late under the deterministic evaluation at a training travel time of 390-430 steps; success-travel's
  300 gave 39.95 arrivals on every seed at 29M with 28.86 contacts.
budget: 60M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
  run.schedule: 29M
variants:
  delay20_limit25_travel350: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0, ppo.travel_limit: 350.0}
