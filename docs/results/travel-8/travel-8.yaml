title: "A constraint on lateness beside the one on contacts, on eight vehicles (PPO-CTDE)"
description: >
  The default recipe on the eight-vehicle proxy of docs/results/cost-critic-8 (one vehicle per entry lane,
  horizon 300, the limit falling from 100 to 5, the constraint from half the budget) with ppo.travel_limit
  100: a second multiplier holds the mean travel time of a vehicle-episode (its steps to arrival, the horizon
  for one that does not arrive) to 100 steps, where the proxy's default takes about 136. Its baseline is
  cost-critic-8's shared arm (the same settings, seeds 0-4), merged with `optima experiment report --with`.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  travel100: {ppo.travel_limit: 100.0}
