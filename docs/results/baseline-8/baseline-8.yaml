title: "The baseline reward on eight vehicles (PPO-CTDE)"
description: >
  The eight-vehicle proxy of docs/results/envs16-8 without the paper's safe-distance and right-of-way terms:
  does the proxy show the 40-vehicle baseline arm's gap to the safe arm (its contacts' limit out of reach)?
  Its safe arm is envs16-8's envs8 (the same settings, seeds 0-4, the same machine and day), merged with
  `optima experiment report --with`.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
  actor.num_envs: 8
variants:
  baseline: {scenario.safe_distance: false, scenario.right_of_way: false}
