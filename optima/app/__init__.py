"""The applications `optima` runs on the library: the local launcher and `optima train`, evaluation, benchmarks.

The command line (optima/cli.py) dispatches to them; `optima experiment` (optima/experiments/) builds on them.
Nothing in optima.sim, optima.rl, optima.algos, optima.wire or the services imports this package."""
