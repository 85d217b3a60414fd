title: "No reversing, on eight vehicles (PPO-CTDE)"
description: >
  The default recipe on the eight-vehicle proxy of docs/results/cost-critic-8 (one vehicle per entry lane,
  horizon 300, the limit falling from 100 to 5, the constraint from half the budget) with scenario.min_speed 0:
  the throttle brakes to a stop and no further. At 40 vehicles the lateness constraint's seed 0
  (docs/results/success-travel) started 41 of its 182 contact onsets on 20 deterministic episodes with a
  reversing vehicle. Its baseline is cost-critic-8's shared arm (the same settings, seeds 0-4), merged with
  `optima experiment report --with`.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  no_reverse: {scenario.min_speed: 0.0}
