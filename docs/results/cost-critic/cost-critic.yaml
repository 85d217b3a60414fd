title: "A cost critic of its own on the limit-25 recipe (PPO-CTDE, 40 vehicles)"
description: >
  limit-25.yaml's delay20_limit25 (the default recipe with the constraint from 20 % of the budget and the
  limit falling from 1000 to 25 over the next 15 %) with ppo.cost_critic separate: the cost's value from a
  critic network of its own instead of a second head on the reward critic's trunk. On that recipe's seed 1
  the shared head's explained variance fell from 0.75-0.79 to 0.27 as contacts grew rare, while the reward
  head's rose to 0.96; with the multiplier near 52 the policy follows the cost advantage for 98 % of its
  step, so a noisy cost value is most of its signal. The eight-vehicle proxy could not decide it (its
  shared head kept 0.59-0.65).
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.crash_penalty_unit: onset
  scenario.safe_distance: true
  scenario.right_of_way: true
variants:
  limit25_separate: {ppo.constraint: pid, ppo.cost_limit: 25.0, ppo.cost_limit_start: 1000.0, ppo.cost_limit_anneal: 0.15, ppo.constraint_delay: 0.2, scenario.cost_out_of_road: 10.0, ppo.cost_critic: separate}
