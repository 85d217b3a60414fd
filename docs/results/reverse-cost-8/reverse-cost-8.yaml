title: "A priced reverse, on eight vehicles (PPO-CTDE)"
description: >
  The default recipe on the eight-vehicle proxy of docs/results/reverse-8 (one vehicle per entry lane, horizon
  300, the limit falling from 100 to 5, the constraint from half the budget) with scenario.cost_reverse: each
  step a vehicle ends moving backwards costs this much in the constraint beside its contacts. Forbidding the
  reverse (min_speed 0) halved the contacts where the policy drove, but 2 of 5 seeds stood still; priced,
  backing out of a stop stays possible. The default arm is the same settings rerun on this tree (cost-critic-8's
  shared arm was run four days earlier).
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  default: {}
  reverse_cost1: {scenario.cost_reverse: 1.0}
  reverse_cost025: {scenario.cost_reverse: 0.25}
