"""The learner alone (default PPO settings, one thread, one learner's batch) for a baseline tree and this one,
fp32 and bf16, alternating rounds so the machine's other load hits all alike.
Usage: python tools/learner_speedup.py BASELINE_TREE [ROUNDS]   (e.g. a `git worktree` of an older commit)"""
import json, statistics, subprocess, sys
from pathlib import Path

here, base = Path(__file__).resolve().parents[1], Path(sys.argv[1]).resolve()
rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
# by path, not by trying the import: an editable install would find optima.app in the installed tree
probe = ("import dataclasses, importlib, json, os; from optima.config import load_config; "
         "bench = importlib.import_module(next(m for m, f in (('optima.app.bench_parts', 'optima/app/bench_parts.py'), "
         "('optima.app.bench_pipeline', 'optima/app/bench_pipeline.py'), ('optima.bench_pipeline', '')) "
         "if not f or os.path.exists(f))); c = load_config(); {set}print(json.dumps(bench.learner_alone(c)))")
precision = "c = dataclasses.replace(c, learner=dataclasses.replace(c.learner, precision='{}')); "
variants = {"baseline fp32": (base, ""),  # trees before learner.precision existed are fp32
            "this fp32": (here, precision.format("fp32")),
            "this bf16": (here, precision.format("bf16"))}
rates = {k: [] for k in variants}
for _ in range(rounds):
    for name, (tree, setting) in variants.items():
        out = subprocess.run([sys.executable, "-c", probe.format(set=setting)], cwd=tree, capture_output=True,
                             text=True, env={"PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"},
                             check=True)
        rates[name].append(float(out.stdout.strip().splitlines()[-1]))
median = {k: statistics.median(v) for k, v in rates.items()}
print(json.dumps({"samples_per_s": median, "rounds": rates,
                  "speedup_vs_baseline": {k: v / median["baseline fp32"] for k, v in median.items()}}, indent=1))
