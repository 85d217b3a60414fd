title: "The baseline arm with a limit it can meet while driving (50), at 29M samples (PPO-CTDE, 40 vehicles)"
description: >
  schedule-29M.yaml's baseline arm (no safe distance, no right-of-way) with ppo.cost_limit 50 instead of 25:
  with the limit at 25 the baseline's multiplier sat at its cap and the policy stood still (seed 0 at 29M;
  at 60M, twice, with or without a lateness guard), its cost 33-74 even while standing. The safe arm's
  training limit of 25 evaluated at 11 crash vehicle-steps; the paper's baseline is 31.43.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: false
  scenario.right_of_way: false
  run.schedule: 29M
variants:
  baseline_limit50: {ppo.constraint: pid, ppo.cost_limit: 50.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0}
