title: "The default recipe at 60M samples, its schedules held at 29M (PPO-CTDE, 40 vehicles)"
description: >
  limit-25.yaml's delay20_limit25 (the default) at 60M samples with run.schedule 29M: the constraint from
  5.8M and at its limit of 25 from 10.15M, the learning rate at its floor from 29M, as in the 29M runs the
  recipe was chosen on; the 60M run whose stages stretched with the budget (constraint from 12M) did worse.
budget: 60M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
  run.schedule: 29M
variants:
  delay20_limit25: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0}
