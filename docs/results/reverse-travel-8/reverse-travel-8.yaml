title: "No reversing with a constraint on lateness, on eight vehicles (PPO-CTDE)"
description: >
  reverse-8.yaml's no_reverse (scenario.min_speed 0: the throttle brakes to a stop and no further) with
  ppo.travel_limit 100, as in docs/results/travel-8: without reversing two of five seeds stood still from the
  first 0.12M samples; the lateness constraint prices standing still. Merged with reverse-8's folder (and
  cost-critic-8's shared arm in it) by `optima experiment report --with`.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  no_reverse_travel100: {scenario.min_speed: 0.0, ppo.travel_limit: 100.0}
