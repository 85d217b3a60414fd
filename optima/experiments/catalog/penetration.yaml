title: "Penetration: CAV policies among human drivers (PPO-CTDE, the default recipe)"
description: >
  Human drivers (highway-env's IDM, lane-following and RegulatedRoad yielding; scenario.human_vehicles) share
  the intersection with the CAVs. One policy is trained with no humans in its scenes, one with half of the
  vehicles human; each is then evaluated at every CAV share, 100 % to 25 % (evaluate_on: the same episodes, the
  humans drawn at random among the vehicles every episode), in cross.md beside its own table. The paper has no
  such table; its closing section names mixed traffic as future work.
budget: 20M
variants:
  trained_without_humans: {scenario.human_vehicles: 0}
  trained_with_humans: {scenario.human_vehicles: 0.5}
evaluate_on:
  cav_100: {scenario.human_vehicles: 0}
  cav_75: {scenario.human_vehicles: 0.25}
  cav_50: {scenario.human_vehicles: 0.5}
  cav_25: {scenario.human_vehicles: 0.75}
