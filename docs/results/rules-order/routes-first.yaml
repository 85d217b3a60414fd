title: "The default recipe with the right-of-way rules' routes first (PPO-CTDE)"
description: >
  The default (staged-delay.yaml's staged_delay30: onset + safe distance + right-of-way alone for the first
  30 % of the budget, then the PID Lagrangian holds crash vehicle-steps plus 10 per out-of-road step to a
  limit falling from 1000 to 50 over the next 15 %) with scenario.right_of_way_rules trying left_turn_yields
  and yield_to_right before first_in_zone: a crossing pair's fault follows from the routes, which the
  vehicles cannot race for, instead of from who entered the conflict zone first. Screened on eight vehicles
  (rules-order-8.yaml); compared with docs/results/default-29M at make train's budget, the same seeds.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  routes_first: {ppo.constraint: pid, ppo.cost_limit: 50.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.3, scenario.cost_out_of_road: 10.0, scenario.right_of_way_rules: [rear_end, off_route, left_turn_yields, yield_to_right, first_in_zone]}
