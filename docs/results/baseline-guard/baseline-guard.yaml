title: "The baseline arm at 60M samples with a lateness guard (travel limit 500), schedules held at 29M"
description: >
  schedule-29M.yaml's delay20_limit25 without the paper's safe-distance and right-of-way terms: the issue's
  baseline-reward target on the recipe with run.schedule 29M. At 29M (stages stretched to the budget) this arm
  stood still on seed 0 (15.33 arrivals) and touched 63.98 on seed 1, the multiplier at its cap; without a guard
  its 60M run on seed 0 slid toward standing by 24M (success 0.70, travel 716). ppo.travel_limit 500 guards
  against standing: a limit the safe arm never reaches (its travel is 270-450 once the constraint starts).
budget: 60M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: false
  scenario.right_of_way: false
  run.schedule: 29M
variants:
  baseline_guard500: {ppo.travel_limit: 500.0, ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0}
