"""CPU seconds per second of each service while training, then while its standalone router is gone, and the
time from a router restart to the next policy version. Usage: python tools/router_cpu.py [OUTDIR]"""
import dataclasses, json, subprocess, sys, time
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_faults import overrides, until, _monitor, learner_version, _cpu_seconds
from optima.config import dump_config, load_config
from optima.app.launcher import free_port
from optima.wire.access import generate_credentials
OUT = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/measure"); OUT.mkdir(parents=True, exist_ok=True)
tmp = OUT
name = f"rc{int(time.time())}"
config = load_config(None, overrides(tmp, name, **{"learner.dist_port": free_port(), "transport.router_wait_s": 60.0}))
run = tmp / name; run.mkdir()
config = dataclasses.replace(config, transport=dataclasses.replace(config.transport, credentials=str(generate_credentials(run / "credentials"))))
(run / "config.yaml").write_text(dump_config(config))
serve = lambda what: subprocess.Popen([sys.executable, "-m", "optima.cli", "serve", *what, "--config", str(run / "config.yaml")], stdout=open(run / f"{what[0]}.log", "a"), stderr=subprocess.STDOUT)
router = serve(["router"]); services = {n: serve([n]) for n in ("inference", "buffer", "learner", "actor")}
m = until(lambda: _monitor(config), 120, "router")
assert m.wait_for(lambda mm: learner_version(mm) >= 3, 120); m.close()
t = {n: _cpu_seconds(p.pid) for n, p in services.items()}; t0 = time.monotonic()
time.sleep(5)
busy = {n: round((_cpu_seconds(p.pid) - t[n]) / (time.monotonic() - t0), 3) for n, p in services.items()}
router.kill(); router.wait()
time.sleep(2)
t = {n: _cpu_seconds(p.pid) for n, p in services.items()}; t0 = time.monotonic()
time.sleep(10)
gone = {n: round((_cpu_seconds(p.pid) - t[n]) / (time.monotonic() - t0), 3) for n, p in services.items()}
router = serve(["router"]); t1 = time.monotonic()
m = until(lambda: _monitor(config), 120, "router again")
v = learner_version(m) if m.wait_for(lambda mm: learner_version(mm) > 0, 120) else 0
m.wait_for(lambda mm: learner_version(mm) >= v + 1, 120)
back = round(time.monotonic() - t1, 1)
m.close()
for p in (router, *services.values()): p.kill()
out = {"cpu_s_per_s_training": busy, "cpu_s_per_s_router_gone": gone, "router_restart_to_next_version_s": back}
print(json.dumps(out)); json.dump(out, open(OUT / "router_cpu.json", "w"))
