title: "The success floor at a pace, the baseline arm at 40 vehicles, 60M samples, its schedules held at 29M (PPO-CTDE)"
description: >
  ppo.constraint_success_floor 0.9 with ppo.constraint_floor_updates 122: while the training success is below
  0.9 x its best since the constraint started, each update takes shortfall / 122 off the share of the cost
  multiplier's integral it keeps (shortfall = 1 - success / (0.9 x best)), so a shortfall held for 122
  updates (1M samples) keeps about exp(-shortfall). The floor of the thirty-first round took all of the
  shortfall each update: on seed 0, from its 29M checkpoint, a dip to 0.864 against 0.877 for 1.5M samples
  took lambda from 46 to 0.65 and the training cost from 48 to 261 (floor-60). The baseline arm (no safe
  distance, no right-of-way) on the default recipe otherwise, at 60M samples: what `make train` reaches alone
  in 60 minutes on the 2-core AMD EPYC (29M in 1,631 s alone).
budget: 60M
set:
  algo.name: ppo
  algo.policy: ctde
  run.schedule: 29M
variants:
  baseline_paced: {scenario.safe_distance: false, scenario.right_of_way: false, ppo.constraint_success_floor: 0.9, ppo.constraint_floor_updates: 122}
