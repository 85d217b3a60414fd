title: "A KL-adaptive learning rate, on eight vehicles (PPO-CTDE)"
description: >
  The default recipe on the eight-vehicle proxy of docs/results/rules-order/rules-order-8.yaml (one vehicle
  per entry lane, horizon 300, the limit falling from 100 to 5, the constraint from half the budget).
  annealed: the default, the learning rate falling linearly to 10 % of ppo.lr at 90 % of the budget;
  kl_adaptive: the same schedule times a factor that ppo.lr_kl_target 0.01 moves (x1.5 after an update under
  half of it, /1.5 over twice it). Annealed, the default's 29M run ended at an approximate KL of 0.004 an
  update with its cost still falling; constant, the KL climbed past 0.03 and the policy lost its exits' gains
  (docs/safe-policies-2026-12-22.md, ninth round): the adaptive step aims between.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  annealed: {}
  kl_adaptive: {ppo.lr_kl_target: 0.01}
