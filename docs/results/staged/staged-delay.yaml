title: "The staged recipe with a longer constrained phase: the constraint from 30 % of the budget (PPO-CTDE)"
description: >
  staged.yaml's staged_exit10 with ppo.constraint_delay 0.3 instead of 0.5: onset + safe distance +
  right-of-way alone for the first 30 % of the budget, then the PID Lagrangian holds crash vehicle-steps plus
  10 per out-of-road step to a limit falling from 1000 to 50 over the next 15 %. At 0.5 the constraint had not
  met its limit when the budget ended (episode cost 77-117 against 50, the multiplier still rising).
budget: 20M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  staged_delay30: {ppo.constraint: pid, ppo.cost_limit: 50.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.3, scenario.cost_out_of_road: 10.0}
