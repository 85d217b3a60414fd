title: "Coordination: CTDE vs CTCE policies (PPO)"
paper: IV
description: >
  The paper's Table IV. CTDE: each vehicle's actor sees its own observation, the critic the global state;
  CTCE: the actor's per-vehicle features are pooled over the vehicles of an environment and given back to each.
budget: 20M
set:
  algo.name: ppo
variants:
  CTDE: {algo.policy: ctde}
  CTCE: {algo.policy: ctce}
