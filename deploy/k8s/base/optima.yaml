# The embedded default: all services as local processes on one 2-core machine (Zenoh on loopback).
# It sets only what differs from the config model's defaults (optima/config.py and the sections it composes,
# each key documented there; tests/test_deploy.py keeps it so): one value per key. Unknown keys are errors.
# Override with `--set section.key=value`, e.g. `optima train --set ppo.lr=3e-4`; `optima train --algo sac
# --policy ctce` picks algo.name (a registered algorithm: ppo, sac, ddpg, td3) and algo.policy (ctde | ctce).
scenario:
  out_of_road_terminal: true   # MetaDrive's multi-agent default; the paper's authors keep such vehicles (docs/training.md)
actor:
  num_envs: 8
inference:
  max_batch: 4
  max_wait_ms: 1.0
buffer:
  batch_sequences: 64        # 64 agent-sequences x 128 steps = 8192 agent-steps per update
