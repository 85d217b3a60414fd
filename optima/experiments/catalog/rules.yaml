title: "Safety terms: baseline vs safe distance vs right-of-way vs both (PPO-CTDE)"
paper: III
description: >
  The paper's Table III on the staged recipe (the default: the crash penalty on a contact's onset, the PID
  constraint from half the budget). The safe-distance penalty over the front lidar beams and the right-of-way
  crash responsibility (the at-fault vehicle of a pair pays twice the crash penalty, the other none), alone and
  together, against the recipe without either.
budget: 20M
set:
  algo.name: ppo
  algo.policy: ctde
variants:
  baseline: {scenario.safe_distance: false, scenario.right_of_way: false}
  safe_distance: {scenario.safe_distance: true, scenario.right_of_way: false}
  right-of-way: {scenario.safe_distance: false, scenario.right_of_way: true}
  safe_distance & right-of-way: {scenario.safe_distance: true, scenario.right_of_way: true}
