"""One learner rank computing PPO gradients on its share of a fixed batch (for test_rl_math)."""

import json
import sys
from pathlib import Path

import torch
import torch.distributed as dist
from safetensors.torch import save_file

from optima.config import LearnerConfig
from optima.rl.model import ActorCritic, PolicySpec
from optima.rl.ppo import Batch, compute_gradients

rank, world, port, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], Path(sys.argv[4])
if world > 1:
    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=world)
torch.manual_seed(0)
model = ActorCritic(PolicySpec(observation_size=5, neighbour_size=4, global_size=6, hidden=(16,)))
g = torch.Generator().manual_seed(1)
m = 64
full = Batch(observation=torch.randn(m, 5, generator=g), neighbours=torch.randn(m, 2, 2, generator=g),
             global_state=torch.randn(m, 6, generator=g), action=torch.randn(m, 2, generator=g),
             log_prob=torch.randn(m, generator=g) - 2, value=torch.randn(m, generator=g),
             advantage=torch.randn(m, generator=g), returns=torch.randn(m, generator=g))
share = full.take(torch.arange(rank, m, world))  # interleaved halves of unequal content
parts = compute_gradients(model, share, LearnerConfig())
save_file({n: p.grad.contiguous() for n, p in model.named_parameters()}, out / f"grad-world{world}-rank{rank}.safetensors")
(out / f"parts-world{world}-rank{rank}.json").write_text(json.dumps(parts))
if world > 1:
    dist.destroy_process_group()
