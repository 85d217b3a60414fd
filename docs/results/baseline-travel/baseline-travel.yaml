title: "The baseline reward under the default's constraint, with a constraint on lateness (PPO-CTDE, 40 vehicles)"
description: >
  baseline-limit25.yaml's arm (the default without safe distance and right-of-way, where the limit of 25 was
  out of reach: the multiplier at its cap of 100 on both seeds, seed 0 standing still) with ppo.travel_limit
  300: standing still now costs the lateness constraint what it saves the contacts' one. 300 steps is under
  what the default's constraint leaves (295-347 on the travel-400 run, seed 0, at 12-15M samples).
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: false
  scenario.right_of_way: false
variants:
  baseline_travel300: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0, ppo.travel_limit: 300.0}
