title: "Safety as a constraint on a policy that already drives: 4M more samples from onset_sd_row's 25M-sample policy (PPO-CTDE)"
description: >
  Every variant starts from the networks of onset_sd_row trained 25M samples alone on seed 0
  (learner.init_from; fresh optimizers, learning rate and multiplier) with the same reward (onset crash penalty,
  safe distance, right-of-way). cont: 4M more samples of that reward (the control); pid: the PID Lagrangian on
  the episode cost (crash vehicle-steps + 1 per out-of-road step), its limit 1000 -> 100 over the first half.
  learner.init_from below is that run's folder on the machine it ran on (docs/results/onset-sdrow-25M holds its
  evaluation and curves): point it at your own run to repeat this.
budget: 4M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
  learner.init_from: /tmp/exp6/runs/onset-sdrow-25M
variants:
  cont: {ppo.constraint: "off"}
  pid: {ppo.constraint: pid, ppo.cost_limit: 100.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.5}
