"""SAC with parameter sharing: `config`, `policy` (the squashed Gaussian actor inference serves), `learner`
(twin critics, Polyak targets, automatic temperature). Its record and buffer strategy: optima/algos/replay.py."""
