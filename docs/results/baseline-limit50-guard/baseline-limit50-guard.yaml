title: "The baseline arm with its limit at 50 and a lateness guard (travel limit 450), at 60M samples, schedules held at 29M (PPO-CTDE, 40 vehicles)"
description: >
  baseline-limit50.yaml's arm with ppo.travel_limit 450: at limit 50 seed 0 slowed from 20M (travel 450 to
  700 steps a vehicle-episode) into a jam (29.96 arrivals, 9.40 timed out) while seed 1 drove at 456 steps
  and 0.99 training success. The guard acts where the slide begins; unlike the limit-25 runs the contacts'
  multiplier is not at its cap (43-53), so the travel multiplier is not drowned. At 60M
  (what make train buys on a faster host): whether the baseline's contacts, still falling at 29M on seed 1
  (171 to 78 in training from 23M), keep falling. The second variant's travel multiplier learns 5x faster
  (ppo.travel_gain 50): the first's stood still from 33-39M, its travel multiplier at 20-40 against 70-80 on
  the contacts.
budget: 60M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: false
  scenario.right_of_way: false
  run.schedule: 29M
variants:
  limit50_guard450: {ppo.constraint: pid, ppo.cost_limit: 50.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0, ppo.travel_limit: 450.0}
  limit50_guard450_gain50: {ppo.constraint: pid, ppo.cost_limit: 50.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0, ppo.travel_limit: 450.0, ppo.travel_gain: 50.0}
