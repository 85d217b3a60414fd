"""One learner rank computing an algorithm's gradients on its share of a fixed batch (for test_rl_math).

The batch holds 8 environment rows of 8 vehicles; rank r of w takes every w-th environment row (so a CTCE
pool is never split) and the same per-row noise the full batch would use.
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from safetensors.torch import save_file

from optima.algos import make_learner
from optima.algos.common import batch_from_arrays
from optima.algos import synthetic_batch
from optima.config import OptimaConfig, from_dict

rank, world, port, out, algo, policy, precision = (int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], Path(sys.argv[4]),
                                                   sys.argv[5], sys.argv[6], sys.argv[7])
if world > 1:
    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=world)
config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 8}, "algo": {"name": algo, "policy": policy,
                                                                             "hidden": [16, 16]},
                                   "learner": {"precision": precision}})
torch.manual_seed(0)
learner = make_learner(config, torch.device("cpu"))
agent, env = synthetic_batch(config, 64, seed=1)
g = torch.Generator().manual_seed(2)
noise_a, noise_b = torch.randn(64, 2, generator=g), torch.randn(64, 2, generator=g)
full = batch_from_arrays(agent, env, "cpu")
share = torch.nonzero(full.agent["env_row"] % world == rank).squeeze(1)
batch = full.take(share)
if algo == "ppo":
    parts = learner.compute_gradients(batch)
elif algo == "sac":
    parts = learner.compute_gradients(batch, noise_a[share], noise_b[share])
else:
    parts = learner.compute_gradients(batch, noise_a[share])
parts["policy_loss"] = parts.get("policy_loss", 0.0)
grads = {f"{m}.{n}": p.grad.contiguous() for m, module in learner.modules.items()
         for n, p in module.named_parameters() if p.grad is not None}
assert grads, "no gradients"
save_file(grads, out / f"grad-world{world}-rank{rank}.safetensors")
(out / f"parts-world{world}-rank{rank}.json").write_text(json.dumps(parts))
if world > 1:
    dist.barrier()  # both ranks done before either tears the group down (gloo aborts on a lopsided exit)
    dist.destroy_process_group()
