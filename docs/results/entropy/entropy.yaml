title: "The entropy bonus divided by 1 + lambda on the limit-25 recipe (PPO-CTDE, 40 vehicles)"
description: >
  limit-25.yaml's delay20_limit25 (the default recipe with the constraint from 20 % of the budget and the
  limit falling from 1000 to 25 over the next 15 %) with ppo.entropy_scale advantage: the entropy bonus
  divided by 1 + lambda as the advantage is. Fixed, under Adam the bonus weighs 1 + lambda times more against
  the policy's objective: 53x at the lambda of 52 that recipe ended at, where seed 0's log-std stopped
  falling at -1.75 from 22M samples on, and the stochastic policy touched twice as much as the deterministic.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  limit25_entropy: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0, ppo.entropy_scale: advantage}
