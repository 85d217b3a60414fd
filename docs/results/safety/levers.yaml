title: "Safety levers: the crash penalty alone vs safety as a constraint (PPO-CTDE)"
description: >
  Two more levers of the safe-policies screen, on the baseline reward. curriculum: episodes of 8, 16, 24, then
  32 vehicles for 100 updates each (about 1.8M samples), then the full 40 (MetaDrive/CoPO train at growing
  density). quiet: the Gaussian policy's log-std starts at -1 (std 0.37) instead of -0.5 (0.61), so that
  exploration noise steers less off the road and the deterministic policy is nearer the one trained.
budget: 4M
set:
  algo.name: ppo
  algo.policy: ctde
variants:
  curriculum: {ppo.constraint: "off", actor.vehicle_curriculum: [8, 16, 24, 32], actor.curriculum_stage_updates: 100}
  quiet: {ppo.constraint: "off", ppo.log_std_init: -1.0}
