title: "The entropy bonus divided by 1 + lambda, on eight vehicles (PPO-CTDE)"
description: >
  The default recipe on the eight-vehicle proxy of docs/results/cost-critic-8 (one vehicle per entry lane,
  horizon 300, the limit falling from 100 to 5, the constraint from half the budget) with ppo.entropy_scale
  advantage: the entropy bonus divided by 1 + lambda as the advantage is. Its baseline is cost-critic-8's
  shared arm (the same settings, seeds 0-4), merged with `optima experiment report --with`.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  advantage: {ppo.entropy_scale: advantage}
