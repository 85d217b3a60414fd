title: "Safety levers: the crash penalty alone vs safety as a constraint (PPO-CTDE)"
description: >
  The safe-policies screen. baseline: the reward's crash and out-of-road penalties alone. pid: the same reward
  with constrained PPO, the PID Lagrangian (Stooke et al. 2020) holding the episode cost (crash vehicle-steps
  plus exits) to ppo.cost_limit, the limit on a curriculum from 200 down to 25 over the first half of the
  budget (held at 25 from the start, the policy learns to stand still: docs/training.md). smooth: the baseline
  reward plus 0.05 x the squared change of the action per step.
budget: 4M
set:
  algo.name: ppo
  algo.policy: ctde
variants:
  baseline: {ppo.constraint: "off"}
  pid: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 200.0, ppo.cost_limit_anneal: 0.5}
  smooth: {ppo.constraint: "off", scenario.penalty_action_change: 0.05}
