title: "The staged recipe on the baseline reward's terms: onset crash penalty, no safe distance or right-of-way (PPO-CTDE)"
description: >
  staged.yaml's staged_exit10 without the paper's two safety terms: the crash penalty on a contact's onset drives
  alone for the first half of the budget, then the PID Lagrangian holds crash vehicle-steps plus 10 per
  out-of-road step to a limit falling from 1000 to 50 over the next 15 %. The recipe's baseline arm, beside
  which the safety terms are judged.
budget: 20M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
variants:
  staged_base: {ppo.constraint: pid, ppo.cost_limit: 50.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.5, scenario.cost_out_of_road: 10.0}
