title: "Safety as a constraint on a policy that already drives, with the exit priced in it (PPO-CTDE)"
description: >
  As finetune.yaml's pid, from onset_sd_row's 25M-sample policy (learner.init_from), with an out-of-road step
  costing 10 in the constraint (scenario.cost_out_of_road) instead of 1. learner.init_from is that run's folder on
  the machine it ran on (docs/results/onset-sdrow-25M): point it at your own run to repeat this.
budget: 4M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
  learner.init_from: /tmp/exp6/runs/onset-sdrow-25M
variants:
  pid_exit10: {ppo.constraint: pid, ppo.cost_limit: 100.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.5, scenario.cost_out_of_road: 10.0}
