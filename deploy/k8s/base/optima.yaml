# The embedded default: all services as local processes on one 2-core machine (Zenoh on loopback).
# Every key is validated against optima/config.py; unknown keys are errors. Override with
# `--set section.key=value`, e.g. `optima train --set ppo.lr=3e-4`.
scenario:
  num_vehicles: 40
  out_of_road_terminal: true   # MetaDrive's multi-agent default; the paper's authors keep such vehicles (docs/training.md)
transport:
  router: tcp/127.0.0.1:0    # port 0: optima train picks a free one and writes it to the run's config.yaml
actor:
  instances: 1
  num_envs: 8
  segment_horizon: 128
inference:
  replicas: 1
  max_batch: 4
  max_wait_ms: 1.0
buffer:
  max_version_gap: 8.0
  batch_sequences: 64        # 64 agent-sequences x 128 steps = 8192 agent-steps per update
  capacity_batches: 2.0
  normalization: reward_and_advantage   # the paper's central reward and advantage normalization
learner:
  instances: 1
algo:
  name: ppo          # ppo | sac | ddpg  (optima train --algo)
  policy: ctde       # ctde | ctce       (optima train --policy)
run:
  name: intersection-40
  budget: 60m
  eval_episodes: 100
