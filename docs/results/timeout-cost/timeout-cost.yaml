title: "A timed-out vehicle priced in the constraint on the limit-25 recipe (PPO-CTDE, 40 vehicles)"
description: >
  limit-25.yaml's delay20_limit25 (the default recipe) with scenario.cost_timeout 10: a vehicle still driving
  when the 1,000-step horizon ends costs 10 in the constraint, as an exit does (both lose the arrival). On
  the default's seed 2, 0.25 of its 0.32 missing arrivals an episode were vehicles still driving at the horizon
  (timed_out, 100 episodes) and 0.07 exits; seed 0's stragglers crept round each other in the box at about
  1 m/s (docs/safe-policies-2026-12-22.md, twelfth round). With the multiplier near 50 the reward's arrival
  term weighs about 2 % of the policy's step, so lateness is priced where the step is decided: in the cost.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  limit25_timeout10: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0, scenario.cost_timeout: 10.0}
