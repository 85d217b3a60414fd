"""The `optima` command line: train, eval, experiment, tune, serve, health, secrets, render, bench."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import sys
from pathlib import Path

from optima.algos import algorithm_of
from optima.config import ALGORITHM_NAMES, RunConfig, parse_value
from optima.process import cpu_list, pin_process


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
        out[key.removeprefix("scenario.")] = parse_value(value)
    return out


def instance_index(text: str) -> int:
    if text == "auto":
        import socket
        import zlib

        return zlib.crc32(socket.gethostname().encode()) % 1_000_000
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"must be a number >= 0 or auto, got {text!r}")
    return int(text)


def cmd_render(args) -> int:
    if args.mcap:
        from optima.sim.render import gif_from_mcap

        gif = args.gif or args.mcap.with_suffix(".gif")
        frames = gif_from_mcap(args.mcap, gif, lidar_vehicle=args.lidar)
        print(f"wrote {gif} ({frames} frames)")
        return 0
    import numpy as np
    from rich.progress import Progress

    from optima.config import ConfigError, ScenarioConfig, from_dict
    from optima.sim.core import IntersectionVecEnv
    from optima.sim.render import record_episode
    from optima.sim.scripted import random_policy, route_follower

    if args.checkpoint:  # a trained policy of any algorithm, on the scenario it was trained on
        from optima.app.evaluate import policy_actions
        from optima.policies import load_policy
        from optima.rl.checkpoint import CheckpointError

        try:
            model, _, run_config = load_policy(args.checkpoint, overrides=tuple(
                f"scenario.{s.removeprefix('scenario.')}" for s in args.set))
        except (CheckpointError, ConfigError) as exc:
            raise SystemExit(f"error: {exc}")
        config = run_config.scenario
        policy = lambda e, r: policy_actions(model, r)
    else:
        try:
            config = from_dict(ScenarioConfig, parse_overrides(args.set), section="scenario")
        except ConfigError as exc:
            raise SystemExit(f"error: {exc}")
        rng = np.random.default_rng(args.seed)
        policy = (lambda e, r: random_policy(e, rng)) if args.policy == "random" else route_follower
    env = IntersectionVecEnv(config, num_envs=1)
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


def _config(args):
    from optima.config import ConfigError, load_config

    overrides = list(getattr(args, "set", []))
    if getattr(args, "budget", None):
        overrides.append(f"run.budget={args.budget}")
    if getattr(args, "name", None):
        overrides.append(f"run.name={args.name}")
    for key in ("algo", "policy"):
        if getattr(args, key, None):
            overrides.append(f"algo.{'name' if key == 'algo' else 'policy'}={getattr(args, key)}")
    try:
        return load_config(getattr(args, "config", None), overrides)
    except ConfigError as exc:
        raise SystemExit(f"error: {exc}")


def cmd_serve(args) -> int:
    import importlib

    from optima.runtime import run_service

    if args.cpus is not None:  # the threads imports started, and every later one by inheritance
        pin_process(args.cpus)
    config = _config(args)
    if args.service == "router":
        from optima.runtime import run_router

        run_router(config)
        return 0
    main = importlib.import_module(f"optima.services.{args.service}.main").main
    if args.parent is not None:
        from optima.process import exit_with_parent

        exit_with_parent(args.parent)
    run_service(args.service, main, config, index=args.instance, resume=args.resume)
    return 0


def cmd_health(args) -> int:
    """Probe a service's /readyz (or /livez): exit 0 when it answers 200, else 1 with the reason."""
    import urllib.error
    import urllib.request

    config = _config(args)
    if config.metrics.port <= 0:
        raise SystemExit(f"error: metrics.port is {config.metrics.port}: health needs the service's fixed port")
    host = {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(config.metrics.bind, config.metrics.bind)
    url = f"http://{'[' + host + ']' if ':' in host else host}:{config.metrics.port}/{'livez' if args.live else 'readyz'}"
    try:
        with urllib.request.urlopen(url, timeout=args.timeout) as response:
            print(f"{url}: {response.read().decode(errors='replace').strip()}")
            return 0
    except urllib.error.HTTPError as exc:
        print(f"error: {url}: {exc.code} {exc.read().decode(errors='replace').strip()}", file=sys.stderr)
    except (urllib.error.URLError, OSError) as exc:
        print(f"error: {url}: unreachable ({getattr(exc, 'reason', exc)})", file=sys.stderr)
    return 1


def cmd_secrets(args) -> int:
    """Passwords for every service (and with --tls-host, a CA and the router's certificate) in one folder."""
    from optima.wire.access import DICTIONARY, generate_credentials
    from optima.wire.tls import CA, generate_tls

    out = Path(args.out)
    if args.keep and (out / DICTIONARY).is_file() and (not args.tls_host or (out / "tls" / CA).is_file()):
        print(f"{out}: secrets exist; kept")
        return 0
    generate_credentials(out)
    if args.tls_host:
        generate_tls(out / "tls", args.tls_host)
    print(f"wrote {out}: transport.credentials={out}" + (f", transport.tls={out / 'tls'}" if args.tls_host else ""))
    return 0


def cmd_train(args) -> int:
    from optima.app.launcher import ServiceFailed
    from optima.app.train import train

    try:
        train(_config(args), resume=args.resume)
    except ServiceFailed:
        return 1  # the one line naming the service and its log is already printed, the evaluation written
    return 0


def cmd_eval(args) -> int:
    from rich.console import Console

    from optima.app.evaluate import evaluate, load_mix, summarize, table
    from optima.app.selection import choose_in
    from optima.policies import load_policy
    from optima.rl.checkpoint import resolve_checkpoint

    if args.episodes < 1 or (args.envs is not None and args.envs < 1):
        raise SystemExit("error: --episodes and --envs must be >= 1")
    if args.record and not args.record.parent.is_dir():
        raise SystemExit(f"error: --record {args.record}: folder {args.record.parent} does not exist")
    if (args.checkpoint is None) == (not args.mix):
        raise SystemExit("error: give --checkpoint, or --mix PATH=VEHICLES for each policy of a mixed scene")
    groups, selection = (), None
    if args.mix:
        model, groups, config = load_mix(args.mix, tuple(args.set))
        path, meta = " + ".join(f"{name}={count}" for name, count in groups), {"version": "mixed"}
    else:
        path, selection = (choose_in(args.checkpoint, tuple(args.set)) if args.select
                           else (resolve_checkpoint(args.checkpoint), None))
        model, meta, config = load_policy(path, overrides=tuple(args.set))
    recorder = None
    if args.record:
        from optima.sim.recording import McapRecorder

        recorder = McapRecorder(args.record)
    try:
        results = evaluate(model, config.scenario, args.episodes, num_envs=args.envs or args.episodes,
                           seed=args.seed, recorder=recorder, progress=not args.json,
                           deterministic=not args.stochastic, groups=groups)
    finally:
        if recorder is not None:
            recorder.close()
    summary = summarize(results)
    if args.json:
        print(json.dumps({"checkpoint": str(path), "version": meta["version"], "stochastic": args.stochastic,
                          "summary": summary, **({"selection": selection} if selection else {})}))
    else:
        kind = "stochastic" if args.stochastic else "deterministic"
        Console().print(table(summary, f"{path} (version {meta['version']}), {args.episodes} {kind} episodes"))
    return 0


def cmd_bench(args) -> int:
    from optima.app.bench import bench_sim

    if args.target == "pipeline":
        from optima.app.bench_pipeline import bench_pipeline

        result = bench_pipeline(_config(args), seconds=args.seconds or 60.0, split=not args.no_split)
    elif args.target == "inference":
        from optima.app.bench_inference import bench_inference

        result = bench_inference(_config(args), seconds=args.seconds or 10.0)
    elif args.target == "learner":
        from optima.app.bench_parts import bench_learner

        config = _config(args)
        if not algorithm_of(config).bf16:
            raise SystemExit(f"error: bench learner compares fp32 and bf16, which {config.algo.name} does not "
                             "implement")
        result = bench_learner(config, force_bf16=args.bf16)
    else:
        result = bench_sim(seconds=args.seconds or 5.0, reference_seconds=args.reference_seconds)
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2))
    if args.json:
        print(json.dumps(result))
    return 0


def cmd_experiment(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from optima.experiments import report, spec

    console = Console()
    if args.action != "list" and not args.target:
        raise SystemExit(f"error: experiment {args.action} needs a "
                         f"{'name (see optima experiment list)' if args.action == 'run' else 'run folder'}")
    if args.action == "list":
        table = Table(box=None, header_style="bold")
        for column in ("experiment", "paper", "variants", "what it compares"):
            table.add_column(column)
        for name, path in spec.available(args.dir).items():
            try:
                e = spec.parse(path)
                table.add_row(name, e.paper and f"Table {e.paper}", ", ".join(e.variants), e.title)
            except spec.ConfigError as exc:
                table.add_row(name, "", "[red]invalid[/red]", str(exc))
        console.print(table)
        console.print(f"declarations: {spec.builtin_dir()} and {args.dir}/<name>.yaml (yours shadow the catalog)")
        return 0
    if args.action == "report":
        if args.merge and args.out is None:
            raise spec.ConfigError("experiment report --with needs --out DIR for the merged table")
        results = report.merge([report.load(folder) for folder in [args.target, *args.merge]])
        out = args.out or Path(args.target)
        out.mkdir(parents=True, exist_ok=True)
        if args.merge:
            (out / "results.json").write_text(json.dumps(results, indent=2))
        report.write_all(results, out, console)
        return 0
    from optima.experiments.runner import Settings, run_experiment

    experiment = spec.find(args.target, args.dir)
    settings = Settings(budget=args.budget or experiment.budget, seeds=args.seeds, first_seed=args.first_seed, user_set=tuple(args.set),
                        base=tuple(args.config or ()), eval_episodes=args.eval_episodes,
                        selection_episodes=args.selection_episodes, candidates=args.candidates)
    try:
        run_experiment(experiment, settings, args.dir, parallel=args.parallel, fresh=args.fresh, console=console)
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


def cmd_tune(args) -> int:
    from rich.console import Console

    from optima.experiments import runner, tune, tune_report

    console = Console()
    if args.action == "report":
        study, search = tune.load(Path(args.target))
        tune_report.write_all(study, search, Path(args.target))
        console.print(tune_report.markdown(study, search))
        return 0
    search = tune.parse(Path(args.target))
    if args.budget:
        search = dataclasses.replace(search, budget=args.budget)
    settings = runner.Settings(budget=search.budget, user_set=tuple(args.set), base=tuple(args.config or ()),
                               eval_episodes=args.eval_episodes, selection_episodes=args.selection_episodes,
                               candidates=args.candidates)
    tune.run_search(search, settings, args.dir, parallel=args.parallel, fresh=args.fresh, trials=args.trials,
                    console=console)
    return 0


def config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", action="append", default=None, metavar="FILE",
                   help="YAML config (default: the embedded local one); repeat to layer a placement file "
                        "over it, key by key")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="config override")


def algo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--algo", choices=ALGORITHM_NAMES, default=None, help="algorithm (algo.name)")
    p.add_argument("--policy", choices=("ctde", "ctce"), default=None, help="policy kind (algo.policy)")


def render_args(render: argparse.ArgumentParser) -> None:
    render.add_argument("--png", type=Path, default=Path("episode.png"))
    render.add_argument("--gif", type=Path, default=None)
    render.add_argument("--steps", type=int, default=200)
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--policy", choices=("follow", "random"), default="follow",
                        help="follow: scripted route follower; random: uniform actions")
    render.add_argument("--lidar", type=int, default=None, metavar="VEHICLE", help="draw this vehicle's lidar")
    render.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    render.add_argument("--mcap", type=Path, default=None, help="turn this `optima eval --record` file into --gif")
    render.add_argument("--checkpoint", type=Path, default=None,
                        help="draw this trained policy (checkpoint, checkpoints or run folder; any algorithm)")


def train_args(train: argparse.ArgumentParser) -> None:
    config_args(train)
    train.add_argument("--budget", default=None, help="training budget: wall-clock (20m, 1h) or samples (8M, 500K) (run.budget)")
    train.add_argument("--name", default=None, help="run name (run.name)")
    algo_args(train)
    train.add_argument("--resume", action="store_true", help="continue the named run from its last checkpoint to the end of its budget")


def serve_args(serve: argparse.ArgumentParser) -> None:
    serve.add_argument("service", choices=("router", "actor", "inference", "buffer", "learner"))
    config_args(serve)
    serve.add_argument("--instance", type=instance_index, default=0,
                       help="replica / rank / actor index; auto: a number from the host name (replicas of a "
                            "Kubernetes Deployment or a compose --scale)")
    serve.add_argument("--resume", action="store_true", help="learner: continue from the run's last checkpoint")
    serve.add_argument("--cpus", type=cpu_list, default=None, metavar="LIST",
                       help="run on these CPUs only, e.g. 0,1 (the local launcher's run.cores)")
    serve.add_argument("--parent", type=int, default=None, metavar="PID",
                       help="exit (as on SIGTERM) when process PID, the launcher that started this one, dies")


def health_args(health: argparse.ArgumentParser) -> None:
    config_args(health)
    health.add_argument("--live", action="store_true", help="liveness (/livez) instead of readiness (/readyz)")
    health.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the answer")


def secrets_args(secrets_cmd: argparse.ArgumentParser) -> None:
    secrets_cmd.add_argument("--out", type=Path, required=True, help="folder (created 0700; files 0600)")
    secrets_cmd.add_argument("--tls-host", action="append", default=[], metavar="NAME",
                             help="a name or address services reach the router by (repeat); adds tls/")
    secrets_cmd.add_argument("--keep", action="store_true", help="leave an existing folder as it is")


def eval_args(evaluate: argparse.ArgumentParser) -> None:
    evaluate.add_argument("--checkpoint", type=Path, default=None, help="checkpoint, checkpoints or run folder")
    evaluate.add_argument("--mix", action="append", default=[], metavar="PATH=VEHICLES",
                          help="several policies in one scene: each checkpoint (or run folder) drives this many "
                               "vehicles, dealt out at random every episode; metrics per group")
    evaluate.add_argument("--episodes", type=int, default=100)
    evaluate.add_argument("--seed", type=int, default=1000)
    evaluate.add_argument("--envs", type=int, default=None,
                          help="environments stepped together (default: all episodes at once)")
    evaluate.add_argument("--json", action="store_true")
    evaluate.add_argument("--record", type=Path, default=None, help="write the first episode to this MCAP file")
    evaluate.add_argument("--select", action="store_true",
                          help="evaluate the best of the run's late checkpoints, as optima train does (run.select_*)")
    evaluate.add_argument("--stochastic", action="store_true",
                          help="sample the policy's actions (exploration noise) instead of its mean action")
    evaluate.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")


def experiment_args(experiment: argparse.ArgumentParser) -> None:
    experiment.add_argument("action", choices=("list", "run", "report"),
                            help="list: the declared experiments; run NAME: train and evaluate every variant x "
                                 "seed (resumes an interrupted run); report DIR: rebuild tables and figures")
    experiment.add_argument("target", nargs="?", default=None,
                            help="run: an experiment name or a .yaml declaration; report: a run folder")
    config_args(experiment)
    experiment.add_argument("--budget", default=None, help="training budget per variant x seed (default: the "
                                                           "declaration's)")
    experiment.add_argument("--seeds", type=int, default=3, help="seeds per variant: FIRST..FIRST+N-1")
    experiment.add_argument("--first-seed", type=int, default=0, metavar="FIRST",
                            help="the first seed (default 0); `report --with` merges folders of other seeds")
    experiment.add_argument("--parallel", type=int, default=1, help="variant x seed runs at a time")
    experiment.add_argument("--fresh", action="store_true", help="start over instead of resuming")
    experiment.add_argument("--with", dest="merge", action="append", default=[], type=Path, metavar="DIR",
                            help="report: merge this run folder's variants into the table (same settings)")
    experiment.add_argument("--out", type=Path, default=None, help="report: where the table goes (default: DIR)")
    experiment.add_argument("--eval-episodes", type=int, default=RunConfig.eval_episodes,
                            help="evaluation episodes of each best model (default: run.eval_episodes, %(default)s)")
    experiment.add_argument("--selection-episodes", type=int, default=RunConfig.select_episodes,
                            help="episodes (seeds of their own) each candidate checkpoint drives to pick the best "
                                 "(default: run.select_episodes, %(default)s)")
    experiment.add_argument("--candidates", type=int, default=RunConfig.select_checkpoints,
                            help="late checkpoints that compete for best "
                                 "(default: run.select_checkpoints, %(default)s)")
    experiment.add_argument("--dir", type=Path, default=Path("experiments"),
                            help="your declarations (<name>.yaml) and the runs' output (<name>/<timestamp>/)")


def tune_args(tune: argparse.ArgumentParser) -> None:
    tune.add_argument("action", choices=("run", "report"),
                      help="run FILE: search the declaration's space with Optuna (resumes the newest matching "
                           "folder); report DIR: rebuild a search's tables and plot from its study")
    tune.add_argument("target", help="run: a .yaml search declaration; report: a search folder")
    config_args(tune)
    tune.add_argument("--budget", default=None, help="each trial's training budget (default: the declaration's)")
    tune.add_argument("--trials", type=int, default=None, help="trials in all (default: the declaration's)")
    tune.add_argument("--parallel", type=int, default=1, help="a trial's seeds trained at a time")
    tune.add_argument("--fresh", action="store_true", help="start a new study instead of resuming")
    tune.add_argument("--eval-episodes", type=int, default=20, help="evaluation episodes of each trial's model")
    tune.add_argument("--selection-episodes", type=int, default=5,
                      help="episodes each candidate checkpoint drives to pick a trial's model")
    tune.add_argument("--candidates", type=int, default=2, help="checkpoints that compete for a trial's model")
    tune.add_argument("--dir", type=Path, default=Path("tune"), help="where searches keep their folders")


def bench_args(bench: argparse.ArgumentParser) -> None:
    bench.add_argument("target", choices=("sim", "pipeline", "learner", "inference"))
    config_args(bench)
    bench.add_argument("--json", action="store_true")
    algo_args(bench)
    bench.add_argument("--seconds", type=float, default=None,
                       help="timed seconds per run (sim: 5, pipeline: 60, inference: 10)")
    bench.add_argument("--reference-seconds", type=float, default=10.0, help="timed seconds for highway-env")
    bench.add_argument("--no-split", action="store_true",
                       help="pipeline: only the configured deployment, not also the paper's split (2 actors, 2 "
                            "inference, 2 learners)")
    bench.add_argument("--bf16", action="store_true",
                       help="learner: measure bf16 also on a CPU without bf16 matrix units (emulated there, slow)")
    bench.add_argument("--out", type=Path, default=None, help="also write the JSON here")


COMMANDS = (  # (name, help, its arguments, what runs it)
    ("render", "top-down PNG of a step and GIF of an episode", render_args, cmd_render),
    ("train", "train on the embedded default: all services as local processes", train_args, cmd_train),
    ("serve", "run one service in the foreground", serve_args, cmd_serve),
    ("health", "probe a service's readiness (or liveness) on its metrics port", health_args, cmd_health),
    ("secrets", "write Zenoh credentials (and TLS certificates) for a deployment", secrets_args, cmd_secrets),
    ("eval", "the paper's metrics of a checkpoint", eval_args, cmd_eval),
    ("experiment", "the paper's comparisons: list, run, report", experiment_args, cmd_experiment),
    ("tune", "a hyperparameter search with Optuna: run, report", tune_args, cmd_tune),
    ("bench", "benchmarks (JSON on the last line with --json)", bench_args, cmd_bench),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="optima", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, help_text, add_arguments, run in COMMANDS:
        command = sub.add_parser(name, help=help_text)
        add_arguments(command)
        command.set_defaults(func=run)
    return parser


def _user_errors() -> tuple[type[BaseException], ...]:
    from optima.configtools import ConfigError
    from optima.rl.checkpoint import CheckpointError

    return ConfigError, CheckpointError, FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError


def main(argv: list[str] | None = None) -> int:
    """Every mistake a user can make ends in one line naming it (`error: ...`) and a non-zero exit."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["bench"]:
        _single_thread()
    if argv[:1] in (["train"], ["experiment"], ["tune"]) and signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        # a shell starts background jobs with SIGINT ignored, and Python then installs no handler: a run must
        # still stop cleanly on `kill -INT`, as on Ctrl-C and SIGTERM
        signal.signal(signal.SIGINT, signal.default_int_handler)
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except _user_errors() as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
