title: "The constraint from 20 % of the budget with the limit at 25 (PPO-CTDE, 40 vehicles)"
description: >
  delay-20.yaml's staged_delay20 (the default recipe with the constraint from 20 % of the budget instead of
  30 %: onset + safe distance + right-of-way alone until then, then the PID Lagrangian holds crash
  vehicle-steps plus 10 per out-of-road step to a limit falling from 1000 over the next 15 %) with the limit at
  25 instead of 50. Where the default's cost met its limit of 50 (seeds 0 and 2, and the constraint from 20 %
  on seed 0) the evaluation gave 28-43 crash vehicle-steps: the limit sets the contacts once met. The earlier
  start leaves 80 % of the budget to meet a lower one; the limit of 15 from 30 % did not converge in 20M.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  delay20_limit25: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0}
