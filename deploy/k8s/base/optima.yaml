# The embedded default: all services as local processes on one 2-core machine (Zenoh on loopback).
# It sets only what differs from the config model's defaults (optima/config.py and the sections it composes,
# each key documented there; tests/test_deploy.py keeps it so): one value per key. Unknown keys are errors.
# Override with `--set section.key=value`, e.g. `optima train --set ppo.lr=3e-4`; `optima train --algo sac
# --policy ctce` picks algo.name (a registered algorithm: ppo, sac, ddpg, td3) and algo.policy (ctde | ctce).
#
# The training recipe is the staged safe one (docs/safe-policies.md): the crash penalty on a
# contact's onset with the paper's safe distance and right-of-way drive alone for the first 20 % of the budget,
# then PPO's PID Lagrangian holds crash vehicle-steps plus 10 per out-of-road step to a limit falling from 1000
# to 25 over the next 15 % (docs/safe-policies-2026-12-22.md, twelfth round). Those stages and the learning
# rate's decay run over at most 29M samples, what the recipe was chosen at: a faster machine's longer hour trains
# on at their end values instead of stretching them (docs/safe-policies.md, twenty-seventh round). The model's
# defaults are the paper's baseline reward; the experiments vary these.
scenario:
  out_of_road_terminal: true   # MetaDrive's multi-agent default; the paper's authors keep such vehicles (docs/training.md)
  crash_penalty_unit: onset    # per-step, it drives vehicles off the road rather than into a jam
  safe_distance: true
  right_of_way: true
  cost_out_of_road: 10.0       # in the constraint only: else leaving the road is the way out of a contact
ppo:
  constraint: pid
  constraint_delay: 0.2        # the constraint waits until the policy drives; from the start it teaches creeping
  cost_limit_start: 1000.0
  cost_limit_anneal: 0.15
run:
  schedule: 29M                # the stages above sit where the 29M-sample runs had them, however long the budget
actor:
  num_envs: 8
inference:
  max_batch: 4
  max_wait_ms: 1.0
buffer:
  batch_sequences: 64        # 64 agent-sequences x 128 steps = 8192 agent-steps per update
