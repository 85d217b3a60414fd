title: "One run, staged: drive first, then the PID constraint with the exit priced in it (PPO-CTDE)"
description: >
  onset + safe distance + right-of-way trains alone for the first half of the budget (the multiplier held at 0,
  ppo.constraint_delay), then the PID Lagrangian holds crash vehicle-steps plus 10 per out-of-road step
  (scenario.cost_out_of_road) to a limit that falls from 1000 to 50 over the next 15 %. The exit's price only
  acts once the policy drives: from the start it taught standing still (onset_pid_exit30).
budget: 20M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  staged_exit10: {ppo.constraint: pid, ppo.cost_limit: 50.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.5, scenario.cost_out_of_road: 10.0}
