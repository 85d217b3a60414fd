title: "The default recipe with the constraint from 20 % of the budget (PPO-CTDE, 40 vehicles)"
description: >
  staged-delay.yaml's staged_delay30 (the default recipe: onset + safe distance + right-of-way alone for the
  first part of the budget, then the PID Lagrangian holds crash vehicle-steps plus 10 per out-of-road step to a
  limit falling from 1000 to 50 over the next 15 %) with ppo.constraint_delay 0.2 instead of 0.3. From 50 % to
  30 % the contacts halved at the same arrivals (sixth round); at 29M the episode cost was still falling when
  the budget ended on every seed, so the constrained phase is what is short.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  staged_delay20: {ppo.constraint: pid, ppo.cost_limit: 50.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0}
