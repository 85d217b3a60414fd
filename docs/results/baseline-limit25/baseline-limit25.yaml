title: "The default without safe distance and right-of-way: the paper's baseline reward under the limit-25 constraint (PPO-CTDE, 40 vehicles)"
description: >
  The default recipe (limit-25.yaml's delay20_limit25: onset crash penalty, the PID Lagrangian from 20 % of
  the budget with the limit falling from 1000 to 25 over the next 15 %, 10 cost per out-of-road step) with
  scenario.safe_distance and scenario.right_of_way off: the paper's baseline reward. The issue's targets ask
  the baseline for 39.5 arrivals and at most 31.43 crash vehicle-steps, and the safe-distance + right-of-way
  arm (the default, limit-25.yaml) for fewer crash vehicle-steps than this one: the paper's direction.
  Merged with limit-25's results, its comparisons give the paired difference seed by seed.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: false
  scenario.right_of_way: false
variants:
  baseline_limit25: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0}
