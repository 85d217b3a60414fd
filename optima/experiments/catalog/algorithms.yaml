title: PPO vs SAC vs DDPG, each training CTDE policies
paper: II
description: >
  The paper's Table II. The same scenario, reward and budget for the three algorithms; each algorithm's own
  settings are the defaults of its config section (ppo, sac, ddpg).
budget: 20M
set:
  algo.policy: ctde
variants:
  PPO: {algo.name: ppo}
  SAC: {algo.name: sac}
  DDPG: {algo.name: ddpg}
