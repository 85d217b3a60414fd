title: "A success floor under the cost multiplier, the baseline arm at 40 vehicles, 29M samples (PPO-CTDE)"
description: >
  ppo.constraint_success_floor 0.9: while the training success is below 0.9 x its best since the constraint
  started, the cost multiplier's integral keeps the share success / (0.9 x best) per update instead of growing.
  The baseline arm (no safe distance, no right-of-way) on the default recipe otherwise (onset crash penalty; the
  PID Lagrangian from 20 % of the schedule, its limit falling from 1000 to 25 over the next 15 %; 10 cost per
  exit): without the floor seed 0 stood still (15.33 arrivals, 18.72 crash vehicle-steps; seed 1 37.70 / 63.98,
  docs/safe-policies-2026-12-24.md, fifteenth round), and with a lateness guard its multiplier rose to 72-81
  while the training success fell from 0.95 to 0 (thirtieth round).
budget: 29M
set:
  algo.name: ppo
  algo.policy: ctde
  run.schedule: 29M
variants:
  baseline_floor90: {scenario.safe_distance: false, scenario.right_of_way: false, ppo.constraint_success_floor: 0.9}
