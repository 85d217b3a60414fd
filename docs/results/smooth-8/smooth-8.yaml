title: "An action-smoothness penalty on the constrained default, on eight vehicles (PPO-CTDE)"
description: >
  The default recipe on the eight-vehicle proxy of docs/results/reverse-cost-8 (one vehicle per entry lane,
  horizon 300, the limit falling from 100 to 5, the constraint from half the budget) with
  scenario.penalty_action_change: this x the squared change of [steering, throttle] since the vehicle's previous
  step, per step. The proxy's policies accelerate at 1.63 m/s^2 on average, the paper's at 0.6; at 4M samples on
  40 vehicles (2026-12-18, before the constraint) 0.05 was tried on one seed only. The default arm is
  reverse-cost-8's, run on the same machine the same day, merged with `optima experiment report --with`.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
variants:
  smooth005: {scenario.penalty_action_change: 0.05}
  smooth02: {scenario.penalty_action_change: 0.2}
