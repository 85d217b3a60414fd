title: "Right-of-way rule order on eight vehicles, where every contact is the opening wave (PPO-CTDE)"
description: >
  The default recipe (the embedded local config) on eight vehicles, one per entry lane, so that the eight
  leaders reach the box together as the 40-vehicle scene's first wave does, at tests/test_learning.py's
  scale (horizon 300, the limit falling from 100 to 5, the constraint from half the budget). in_zone_first:
  the rules' default order, where a crossing pair's fault goes to the later entrant of the conflict zone
  (first_in_zone before yield_to_right); routes_first: left_turn_yields and yield_to_right before
  first_in_zone, so a crossing pair's fault follows from the routes, which the vehicles cannot race for.
  The *_reward variants drop the constraint, where the reward's at-fault term is the only price of a contact.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  in_zone_first: {}
  routes_first: {scenario.right_of_way_rules: [rear_end, off_route, left_turn_yields, yield_to_right, first_in_zone]}
  in_zone_first_reward: {ppo.constraint: "off"}
  routes_first_reward: {ppo.constraint: "off", scenario.right_of_way_rules: [rear_end, off_route, left_turn_yields, yield_to_right, first_in_zone]}
