"""The contacts no policy can avoid: every vehicle brakes as hard as it can from the first step (throttle -1
until it stands, steering 0), so whatever still touches was going to. Counts crash vehicle-steps (the paper's
unit) over the first STEPS steps of SCENES scenes, and how many vehicles ever stand in the box together.
Usage: python tools/brake_floor.py [SCENES] [STEPS] [SEED]"""
import sys

import numpy as np

from optima.sim.core import IntersectionVecEnv

scenes = int(sys.argv[1]) if len(sys.argv) > 1 else 32
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 40
seed = int(sys.argv[3]) if len(sys.argv) > 3 else 7
env = IntersectionVecEnv(num_envs=scenes)
env.reset(seed=seed)
cfg, box = env.config, env.geo.box_half
contacts, in_box = np.zeros(scenes), np.zeros(scenes)
for _ in range(steps):
    throttle = np.where(env.state.speed > 0.05, -1.0, 0.0)
    env.step(np.stack([np.zeros_like(throttle), throttle], -1).astype(np.float32))  # [steering, throttle]
    st = env.state
    contacts += st.touching.any(axis=2).sum(axis=1)
    in_box = np.maximum(in_box, ((np.abs(st.x) < box) & (np.abs(st.y) < box) & st.present).sum(axis=1))
print(f"{cfg.num_vehicles} vehicles spawned at {cfg.initial_speed[0]:g}-{cfg.initial_speed[1]:g} m/s, "
      f"{cfg.spawn_first_gap:g} m from the box, all braking at {cfg.max_acceleration:g} m/s^2 for {steps} steps:")
print(f"  crash vehicle-steps per scene: mean {contacts.mean():.2f}, max {contacts.max():.0f}; scenes with a "
      f"contact: {(contacts > 0).sum()} of {scenes}")
print(f"  most vehicles in the box at once: mean {in_box.mean():.2f}; the fastest after: "
      f"{env.state.speed.max():.2f} m/s")
