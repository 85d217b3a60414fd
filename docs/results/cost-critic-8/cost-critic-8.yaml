title: "A cost critic of its own, on eight vehicles (PPO-CTDE)"
description: >
  The default recipe on the eight-vehicle proxy of docs/results/rules-order/rules-order-8.yaml (one vehicle
  per entry lane, horizon 300, the limit falling from 100 to 5, the constraint from half the budget).
  shared: the default, the cost's value a second head on the reward critic's trunk; separate:
  ppo.cost_critic separate, a critic network of its own. At 40 vehicles the shared head's explained variance
  fell from 0.75 to 0.27 as contacts grew rare while the reward head's rose to 0.96 (docs/safe-policies-2026-12-22.md,
  twelfth round): the cost advantage the constrained phase follows got noisier as it succeeded.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  shared: {}
  separate: {ppo.cost_critic: separate}
