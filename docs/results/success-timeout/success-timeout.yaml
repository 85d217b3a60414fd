title: "The constraint from a training success of 0.65, a timed-out vehicle costing 10 in it (PPO-CTDE, 40 vehicles)"
description: >
  success-start.yaml's limit25_success65 (the constraint from a training success of 0.65, from 5 % by 30 % of
  the budget, the limit falling from 1000 to 25 over 15 %) with scenario.cost_timeout=10: a vehicle the horizon
  cuts off costs 10 in the constraint, an exit's price. Priced on the fixed 20 % start (the sixteenth round) it
  put seed 0 on time (39.93 arrivals, 0.02 timed out) but made the limit unreachable for seed 2, which drove
  poorly when the constraint started; the start on a measure waits until the policy drives.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  success65_timeout10: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.05, ppo.constraint_start_success: 0.65, ppo.constraint_start_by: 0.3, scenario.cost_out_of_road: 10.0, scenario.cost_timeout: 10.0}
