"""DDPG with parameter sharing: `config`, `policy` (the deterministic actor inference serves, with exploration
noise for actors), `learner` (critic target with optional TD3 smoothing, deterministic policy gradient,
Polyak targets). Its record and buffer strategy: optima/algos/replay.py."""
