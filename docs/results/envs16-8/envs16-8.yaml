title: "Sixteen environments an actor against eight, on eight vehicles (PPO-CTDE)"
description: >
  The eight-vehicle proxy of docs/results/travel-8 (one vehicle per entry lane, horizon 300, the limit falling
  from 100 to 5, the constraint from half the budget) with actor.num_envs 16 against the embedded default's 8:
  16 environments an actor reached 0.42 of the machine's bound against 0.33-0.40 and halved the learner's wait
  for a batch, at twice the mean version gap (docs/performance.md, 2026-12-25). Does the staler data learn as
  well?
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  envs8: {actor.num_envs: 8}
  envs16: {actor.num_envs: 16}
