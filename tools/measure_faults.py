"""Recovery time and counted loss per fault (kill -9 of actor, inference, buffer, learner, 20 s apart) on the
default 40-vehicle config. Usage: python tools/measure_faults.py [OUTDIR]  (writes faults.json)"""
import json, os, signal, subprocess, sys, time
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_faults import children, serving, learner_version, _monitor, until
from optima.config import load_config
from optima.app.launcher import free_port
from optima.rl.checkpoint import latest_checkpoint, read_meta, read_published

OUT = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/measure"); OUT.mkdir(parents=True, exist_ok=True)
root = OUT
sets = [f"run.runs_dir={root}", f"run.name=m{int(time.time())}", f"transport.router=tcp/127.0.0.1:{free_port()}",
        "run.eval_episodes=10", "run.eval_envs=10", "learner.checkpoint_every_s=30"]
config = load_config(None, sets)
run = root / config.run.name
cmd = [sys.executable, "-m", "optima.cli", "train", "--budget", "6m"]
for s in sets: cmd += ["--set", s]
launcher = subprocess.Popen(cmd, stdout=open(root / "train.log", "w"), stderr=subprocess.STDOUT)
m = until(lambda: _monitor(config), 120, "router")
assert m.wait_for(lambda m: learner_version(m) >= 3 and serving(m, "actor"), 300)
rows = []
def rate_after(t0):
    v = learner_version(m); assert m.wait_for(lambda mm: learner_version(mm) >= v + 1, 300)
    return time.monotonic() - t0
for service in ("actor", "inference", "buffer", "learner"):
    old = {s.header.instance for s in m.of(service)}
    time.sleep(20)
    lost = {}
    pid = children(launcher.pid, service)[0]
    if service == "learner":
        os.kill(pid, signal.SIGSTOP)
        pub = read_published(run / "checkpoints")["version"]; ck = latest_checkpoint(run / "checkpoints")
        lost["updates"] = max(0, pub - (read_meta(ck)["version"] if ck else 0))  # saved before published: 0
    if service == "buffer":
        b = serving(m, "buffer")[0].counters; lost["sequences (last status)"] = b["sequences_queued"]
    v0 = learner_version(m)
    t0 = time.monotonic(); os.kill(pid, signal.SIGKILL)
    assert m.wait_for(lambda mm: serving(mm, service, old), 300)
    back = time.monotonic() - t0
    vnow = learner_version(m)
    assert m.wait_for(lambda mm: learner_version(mm) > max(vnow, v0), 300)
    rows.append({"fault": f"kill -9 {service}", "replacement serving s": round(back, 1),
                 "next policy version s": round(time.monotonic() - t0, 1), **lost})
    print(rows[-1], flush=True)
m.close()
rc = launcher.wait()
report = json.loads((run / "eval.json").read_text())["run"]
print(json.dumps({"rows": rows, "run": report, "rc": rc}, indent=1))
json.dump({"rows": rows, "run": report}, open(OUT / "faults.json", "w"), indent=1)
