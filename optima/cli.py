"""The `optima` command line: render, bench (and, with the training system, train/eval/serve)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import yaml


def _single_thread() -> None:
    """Benchmarks quote one thread: pin every math library before it loads."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"


def parse_overrides(pairs: list[str]) -> dict:
    """`--set key=value` pairs (YAML values) for the scenario config."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise SystemExit(f"--set expects key=value, got {pair!r}")
        key = key.removeprefix("scenario.")
        out[key] = yaml.safe_load(value)
    return out


def cmd_render(args) -> int:
    import numpy as np
    from rich.progress import Progress

    from optima.config import ConfigError, ScenarioConfig, from_dict
    from optima.sim.core import IntersectionVecEnv
    from optima.sim.render import record_episode
    from optima.sim.scripted import random_policy, route_follower

    try:
        config = from_dict(ScenarioConfig, parse_overrides(args.set), section="scenario")
    except ConfigError as exc:
        raise SystemExit(f"error: {exc}")
    env = IntersectionVecEnv(config, num_envs=1)
    rng = np.random.default_rng(args.seed)
    policy = (lambda e, r: random_policy(e, rng)) if args.policy == "random" else route_follower
    with Progress() as progress:
        task = progress.add_task("rendering", total=args.steps)
        metrics = record_episode(env, policy, args.steps, seed=args.seed, png=args.png, gif=args.gif,
                                 lidar_vehicle=args.lidar, progress=lambda t: progress.update(task, completed=t))
    for path in (args.png, args.gif):
        if path:
            print(f"wrote {path}")
    if metrics:
        print(json.dumps(metrics))
    return 0


def cmd_bench(args) -> int:
    from optima.bench import bench_sim

    if args.target != "sim":
        raise SystemExit(f"unknown benchmark {args.target!r}")
    result = bench_sim(seconds=args.seconds, reference_seconds=args.reference_seconds)
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2))
    if args.json:
        print(json.dumps(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="optima", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    render = sub.add_parser("render", help="top-down PNG of a step and GIF of an episode")
    render.add_argument("--png", type=Path, default=Path("episode.png"))
    render.add_argument("--gif", type=Path, default=None)
    render.add_argument("--steps", type=int, default=200)
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--policy", choices=("follow", "random"), default="follow",
                        help="follow: scripted route follower; random: uniform actions")
    render.add_argument("--lidar", type=int, default=None, metavar="VEHICLE", help="draw this vehicle's lidar")
    render.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    render.set_defaults(func=cmd_render)
    bench = sub.add_parser("bench", help="benchmarks (JSON on the last line with --json)")
    bench.add_argument("target", choices=("sim",))
    bench.add_argument("--json", action="store_true")
    bench.add_argument("--seconds", type=float, default=5.0, help="timed seconds per fast-backend run")
    bench.add_argument("--reference-seconds", type=float, default=10.0, help="timed seconds for highway-env")
    bench.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["bench"]:
        _single_thread()
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
