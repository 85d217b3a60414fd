title: "A constraint on lateness beside the one on contacts (PPO-CTDE, 40 vehicles)"
description: >
  limit-25.yaml's delay20_limit25 (the default recipe: the constraint from 20 % of the budget, its limit
  falling from 1000 to 25 over 15 %) with ppo.travel_limit 400: a second multiplier (gains 10x the cost's,
  ppo.travel_gain) holds the mean travel time of a training vehicle-episode (its steps to arrival, the horizon
  for one that does not arrive) to 400 steps. The default's seeds arrive after 460-472 steps on average and
  their multipliers of 38-54 weigh the reward's arrival terms at 2-3 %; on the eight-vehicle proxy
  (docs/results/travel-8) the same lever gave +0.53 [0.25, 0.86] arrivals and -0.40 exits at no clear cost in
  contacts (+5.7 [-2.2, 14.4]).
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  travel400: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0, ppo.travel_limit: 400.0}
