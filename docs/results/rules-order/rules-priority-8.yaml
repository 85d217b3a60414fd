title: "Observed priority on eight vehicles, where every contact is the opening wave (PPO-CTDE)"
description: >
  rules-order-8.yaml's constrained variants with scenario.observe_priority: every neighbour feature row says
  what the right-of-way rules, in the variant's order, would say if the two vehicles touched now (+1 this one
  must yield, -1 the other, 0 neither), so a policy sees who has priority instead of inferring it from
  positions and headings. Merged with rules-order-8's results (the same settings and seeds).
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  in_zone_first_priority: {scenario.observe_priority: true}
  routes_first_priority: {scenario.observe_priority: true, scenario.right_of_way_rules: [rear_end, off_route, left_turn_yields, yield_to_right, first_in_zone]}
