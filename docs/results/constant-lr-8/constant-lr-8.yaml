title: "A constant learning rate for the constrained phase, on eight vehicles (PPO-CTDE)"
description: >
  The default recipe on the eight-vehicle proxy of docs/results/rules-order/rules-order-8.yaml (one vehicle per entry lane, horizon
  300, the limit falling from 100 to 5, the constraint from half the budget). annealed: the default, the
  learning rate falling linearly to 10 % of ppo.lr at 90 % of the budget; constant: ppo.anneal_lr off. In the
  default's 29M run (seed 2) the episode cost was still falling when the budget ended while the learning rate
  had reached 3e-5, the approximate KL 0.004 and the clip fraction 0.04 an update: the constrained phase
  learns at a tenth of the rate the reward phase did.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  annealed: {}
  constant: {ppo.anneal_lr: false}
