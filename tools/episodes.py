"""What the checkpoint-diagnosis tools (exit_sites.py, contact_sites.py) share: their command line
(CHECKPOINT_DIR [EPISODES] [--stochastic]), the checkpoint's policy and its scenes from evaluation seed 2000,
and where on the road a vehicle is."""
import sys
from pathlib import Path

import numpy as np
import torch

from optima.policies import load_policy
from optima.sim.core import IntersectionVecEnv

ZONES = ("approach", "box", "exit arm")


def open_episodes(argv=None):
    """(checkpoint, episodes, stochastic, policy, config, env, first StepResult) from the command line; one
    thread and a fixed torch seed, so that a sampled run repeats."""
    argv = sys.argv[1:] if argv is None else argv
    args = [a for a in argv if not a.startswith("--")]
    checkpoint, episodes = Path(args[0]), int(args[1]) if len(args) > 1 else 10
    torch.set_num_threads(1)
    torch.manual_seed(0)
    policy, _, config = load_policy(checkpoint)
    env = IntersectionVecEnv(config.scenario, num_envs=episodes)
    return checkpoint, episodes, "--stochastic" in argv, policy, config, env, env.reset(seed=2000)


def zone(x: float, y: float, heading: float, box: float) -> str:
    """The box (|x|, |y| <= box), else the approach when heading towards the centre, else the exit arm."""
    if max(abs(x), abs(y)) <= box:
        return "box"
    return "approach" if x * np.cos(heading) + y * np.sin(heading) < 0 else "exit arm"
