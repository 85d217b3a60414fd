title: "Safety levers: the staged recipe (the default) against its parts (PPO-CTDE)"
description: >
  recipe: the default (optima/configs/local.yaml): the crash penalty on a contact's onset with safe distance and
  right-of-way alone for the first half of the budget, then the PID Lagrangian (Stooke et al. 2020) holds the
  episode cost (crash vehicle-steps plus 10 per out-of-road step) to a limit falling from 1000 to 50 over the
  next 15 %. no_constraint: the same reward, ppo.constraint off. per_step: the paper's baseline reward (the
  crash penalty on every vehicle-step in contact, no safe distance or right-of-way), no constraint. smooth: the
  recipe plus 0.05 x the squared change of the action per step.
budget: 20M
set:
  algo.name: ppo
  algo.policy: ctde
variants:
  recipe: {}
  no_constraint: {ppo.constraint: "off"}
  per_step: {ppo.constraint: "off", scenario.crash_penalty_unit: vehicle_step, scenario.safe_distance: false, scenario.right_of_way: false}
  smooth: {scenario.penalty_action_change: 0.05}
