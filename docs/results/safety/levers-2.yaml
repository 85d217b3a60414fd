title: "Safety levers, second round: the throttle's meaning, the batch, the crash penalty's shape, the exit's price (PPO-CTDE)"
description: >
  The variants of the second round of the lever screen (2026-12-18), run from declarations with a few of them
  at a time and merged into docs/results/safety (docs/safe-policies.md); a
  variant that did clearly worse than every baseline seed on seed 0 was stopped there (screened out).
  target_speed: the throttle names a target speed (highway-env's speed controller follows it). wide: 256
  agent-sequences per update, 16 minibatches. onset: the crash penalty once per other vehicle a vehicle starts
  touching. onset_step2: onset plus 2 per vehicle-step in contact. onset_pid: onset under the PID constraint,
  limit 1000 -> 100 over the first half. onset_pid_exit30: the same with an exit costing 30 in the constraint.
  forfeit: the baseline reward, an exit gives back the progress reward earned. onset_sd_row: onset with the
  paper's safe distance and right-of-way.
budget: 4M
set:
  algo.name: ppo
  algo.policy: ctde
variants:
  target_speed: {ppo.constraint: "off", scenario.throttle: target_speed}
  wide: {ppo.constraint: "off", buffer.batch_sequences: 256, ppo.minibatches: 16}
  onset: {ppo.constraint: "off", scenario.crash_penalty_unit: onset}
  onset_step2: {ppo.constraint: "off", scenario.crash_penalty_unit: onset, scenario.penalty_in_contact: 2.0}
  onset_pid: {ppo.constraint: pid, scenario.crash_penalty_unit: onset, ppo.cost_limit: 100.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.5}
  onset_pid_exit30: {ppo.constraint: pid, scenario.crash_penalty_unit: onset, scenario.cost_out_of_road: 30.0, ppo.cost_limit: 100.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.5}
  forfeit: {ppo.constraint: "off", scenario.out_of_road_forfeit: 1.0}
  onset_sd_row: {ppo.constraint: "off", scenario.crash_penalty_unit: onset, scenario.safe_distance: true, scenario.right_of_way: true}
