"""The learning test's setting (tests/test_learning.py) on several seeds, with overrides: the arrival rate of
each seed's 20-episode evaluation after the test's 200K samples, as a table and JSON. It made the seed table of
docs/training.md ("How reliably PPO learns the small scenario"); a change of the learner's numbers is judged on
it, not on the test's two seeds.
Usage: python tools/learning_seeds.py [--seeds 0-5] [--jobs 2] [--set section.key=value ...]
  e.g. the test before 2026-12-17: --set scenario.out_of_road_terminal=false --set buffer.normalization=advantage"""
import argparse
import importlib.util
import json
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def learning_test():
    spec = importlib.util.spec_from_file_location("learning_test", ROOT / "tests" / "test_learning.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def seed_range(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=seed_range, default=seed_range("0-5"), help="e.g. 0-5 or 3")
    parser.add_argument("--jobs", type=int, default=2, help="seeds trained at the same time, one thread each")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)  # a child: one seed, prints its rate
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from optima.configtools import apply_overrides

    test = learning_test()
    setting = apply_overrides(test.SETTING, args.overrides)  # a copy: SETTING itself is left as it is
    if args.one is not None:
        print(json.dumps({"seed": args.one, "arrivals": test.arrivals_after_training(setting, args.one)}))
        return

    def run(seed: int) -> float:
        command = [sys.executable, __file__, "--one", str(seed)] + [f"--set={o}" for o in args.overrides]
        out = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
        if out.returncode != 0:
            raise SystemExit(f"seed {seed} failed: {out.stderr.strip().splitlines()[-1:]}")
        rate = json.loads(out.stdout.strip().splitlines()[-1])["arrivals"]
        print(f"seed {seed}: {100 * rate:5.1f} % arrivals", file=sys.stderr, flush=True)
        return rate

    with ThreadPoolExecutor(args.jobs) as pool:
        rates = dict(zip(args.seeds, pool.map(run, args.seeds)))
    print(f"{'seed':>6} {'arrivals %':>11}", file=sys.stderr)
    for seed, rate in rates.items():
        print(f"{seed:>6} {100 * rate:>11.1f}", file=sys.stderr)
    print(f"{'mean':>6} {100 * statistics.mean(rates.values()):>11.1f}", file=sys.stderr)
    print(json.dumps({"overrides": args.overrides, "samples": test.SAMPLES, "arrivals": rates,
                      "mean": statistics.mean(rates.values()), "min": min(rates.values())}))


if __name__ == "__main__":
    main()
