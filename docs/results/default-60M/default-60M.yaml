title: "The default recipe at 60M samples (PPO-CTDE, 40 vehicles)"
description: >
  limit-25.yaml's delay20_limit25 (the default) at 60M samples instead of 29M: what the 60-minute budget
  reaches alone on a 2-core EPYC with AVX-512 bf16, where at 29M the cost was still falling and the
  multiplier rising.
budget: 60M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
  run.schedule: budget         # its stages stretched with the budget, as the default had them when it ran
variants:
  delay20_limit25: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0}
