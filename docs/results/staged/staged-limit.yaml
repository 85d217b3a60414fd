title: "The staged recipe held to a lower limit: 15 crash vehicle-steps per episode instead of 50 (PPO-CTDE)"
description: >
  staged-delay.yaml's staged_delay30 (the constraint from 30 % of the budget) with ppo.cost_limit 15: the
  paper's 12.61 crash vehicle-steps with safe distance and right-of-way is below the 50 the recipe holds to,
  and at 50 the deterministic policy evaluated near its training episodes' cost (38-42 against 41-51).
budget: 20M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  staged_limit15: {ppo.constraint: pid, ppo.cost_limit: 15.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.3, scenario.cost_out_of_road: 10.0}
