title: "The constraint from a training success, with a constraint on lateness (PPO-CTDE, 40 vehicles)"
description: >
  success-start.yaml's limit25_success65 (the constraint from where the training success first reaches 0.65,
  no earlier than 5 % and by 30 % of the budget; contacts 11.84 [6.70, 18.72] but 2.36 vehicles timed out)
  with ppo.travel_limit 300: a second multiplier holds the mean travel time of a training vehicle-episode to
  300 steps. The travel-400 run on the default recipe (seed 0, stopped at 15.6M) measured 295-347 steps under
  a cost multiplier of 42-48, so 400 did not bind; 300 is under what the default's constraint leaves.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  success65_travel300: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.05, ppo.constraint_start_success: 0.65, ppo.constraint_start_by: 0.3, scenario.cost_out_of_road: 10.0, ppo.travel_limit: 300.0}
