title: "The throttle as a signed target speed (throttle 0 stands still), on eight vehicles, the baseline arm (PPO-CTDE)"
description: >
  scenario.throttle signed_speed: throttle 0..1 onto 0..15 m/s, -1..0 onto -5..0 m/s, so an untrained policy stands still; otherwise as docs/results/throttle-8 (target_speed, linear onto -5..15 m/s). The eight-vehicle proxy of docs/results/envs16-8 (its envs8 arm is the safe arm with the acceleration
  throttle; docs/results/baseline-8 the baseline arm) with scenario.throttle target_speed: the throttle sets a
  speed that highway-env's controller follows, so noise on it is mean-reverting where noise on an acceleration
  integrates into a random walk of the speed. At 40 vehicles the baseline arm's contacts are slow bumps in the
  box, 41 % of their onsets by a reversing vehicle (docs/safe-policies.md, thirtieth round): inching that an
  acceleration throttle invites.
budget: 400K
set:
  scenario.num_vehicles: 8
  scenario.horizon: 300
  ppo.cost_limit: 5.0
  ppo.cost_limit_start: 100.0
  ppo.constraint_delay: 0.5
  actor.num_envs: 8
  scenario.throttle: signed_speed
variants:
  signed_baseline: {scenario.safe_distance: false, scenario.right_of_way: false}
