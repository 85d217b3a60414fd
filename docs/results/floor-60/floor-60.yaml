title: "A success floor under the cost multiplier, the baseline arm at 40 vehicles, 60M samples, its schedules held at 29M (PPO-CTDE)"
description: >
  ppo.constraint_success_floor 0.9: while the training success is below 0.9 x its best since the constraint
  started, the cost multiplier's integral keeps the share success / (0.9 x best) per update instead of growing.
  The baseline arm (no safe distance, no right-of-way) on the default recipe otherwise (onset crash penalty; the
  PID Lagrangian from 20 % of the schedule, its limit falling from 1000 to 25 over the next 15 %; 10 cost per
  exit): without the floor seed 0 stood still (15.33 arrivals, 18.72 crash vehicle-steps; seed 1 37.70 / 63.98,
  docs/safe-policies-2026-12-24.md, fifteenth round), and with a lateness guard its multiplier rose to 72-81
  while the training success fell from 0.95 to 0 (thirtieth round). At 29M (floor-40) seeds 0-2 made 37.77 arrivals
  and 50.25 crash vehicle-steps; these runs go on from those runs' 29M checkpoints to 60M, what `make train`
  reaches alone in 60 minutes on the 2-core AMD EPYC (29M in 1,631 s alone).
budget: 60M
set:
  algo.name: ppo
  algo.policy: ctde
  run.schedule: 29M
variants:
  baseline_floor90: {scenario.safe_distance: false, scenario.right_of_way: false, ppo.constraint_success_floor: 0.9}
