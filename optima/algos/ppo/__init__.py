"""PPO with parameter sharing over the vehicles: `config` (settings), `record` (what the actor records per
step and what a batch carries), `store` (the buffer's on-policy queue: version-gap rule, GAE, central
normalization), `policy` (the inference-side actor-critic) and `learner` (loss and update), read in that order."""
