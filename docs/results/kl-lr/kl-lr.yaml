title: "The default recipe with a KL-adaptive learning rate (PPO-CTDE, 40 vehicles)"
description: >
  staged-delay.yaml's staged_delay30 (the default recipe: onset + safe distance + right-of-way alone for the
  first 30 % of the budget, then the PID Lagrangian holds crash vehicle-steps plus 10 per out-of-road step to
  a limit falling from 1000 to 50 over the next 15 %) with ppo.lr_kl_target 0.01: the annealed learning rate
  times a factor raised by 1.5 after an update whose approximate KL is under 0.005 and lowered by 1.5 over
  0.02. The default's constrained phase ended at a KL of 0.004 an update, its cost still falling; a constant
  rate overshot (KL past 0.03) and lost the exits' gains (docs/safe-policies-2026-12-22.md, ninth round).
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  kl_adaptive: {ppo.constraint: pid, ppo.cost_limit: 50.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.3, scenario.cost_out_of_road: 10.0, ppo.lr_kl_target: 0.01}
