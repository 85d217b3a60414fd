title: "The constraint from a training success of 0.65 (PPO-CTDE, 40 vehicles)"
description: >
  limit-25.yaml's delay20_limit25 (the default recipe) whose constraint starts when the buffer's training
  success (the fraction of its recent training vehicle-episodes that arrived) first reaches 0.65, no earlier
  than 5 % of the budget and by 30 % at the latest, instead of at a fixed 20 %; the limit's curriculum (1000
  to 25 over 15 %) runs from that start. Without the constraint the training success stops near 0.70 after
  about 11 % of the budget (a waiting run's seed 0: 0.70 at 3.2M samples, 0.66-0.73 to 8.6M while its crash
  vehicle-steps rose from 670 to 1,000-1,370), and under it the earlier runs rose to 0.9 and more; the
  default's seeds met the limit only at 94-99 % of the budget. A start at the plateau gives the constraint
  more of the budget on a fast seed and waits for a slow one.
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  limit25_success65: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.05, ppo.constraint_start_success: 0.65, ppo.constraint_start_by: 0.3, scenario.cost_out_of_road: 10.0}
