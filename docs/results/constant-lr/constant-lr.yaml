title: "The default recipe with a constant learning rate (PPO-CTDE, 40 vehicles)"
description: >
  staged-delay.yaml's staged_delay30 (the default recipe: onset + safe distance + right-of-way alone for the
  first 30 % of the budget, then the PID Lagrangian holds crash vehicle-steps plus 10 per out-of-road step to
  a limit falling from 1000 to 50 over the next 15 %) with ppo.anneal_lr off. Annealed, the learning rate is
  at a tenth of ppo.lr from 90 % of the budget, while the constraint is still lowering the episode cost: in
  the default's 29M run (seed 2) the approximate KL per update fell from 0.017 to 0.004 and the clipped
  fraction from 0.20 to 0.04 over the constrained phase.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  constant_lr: {ppo.constraint: pid, ppo.cost_limit: 50.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.3, scenario.cost_out_of_road: 10.0, ppo.anneal_lr: false}
