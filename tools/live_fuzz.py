"""Live fuzz: a running `optima train`, 10,500 malformed messages sent with an actor's credential, each one
rejected by the receiver's own validation when run here first; the services' rejection counters must rise by
exactly as many, and training must go on. Usage: python tools/live_fuzz.py [OUTDIR]  (writes live_fuzz.json)"""
import json, subprocess, sys, time
from pathlib import Path
import numpy as np
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import test_fuzz as F
from test_faults import _monitor, until, learner_version
from optima.config import load_config
from optima.app.launcher import free_port
from optima.algos import record_schema
from optima.algos.schema import Dims, parse_segment
from optima.wire.codec import WireError, decode, messages_pb2, Sender
from optima.wire.keys import KeySpace, publisher
from optima.wire.session import open_session
from optima.services.inference.main import parse_request
rng = np.random.default_rng(0)
OUT = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/measure"); OUT.mkdir(parents=True, exist_ok=True)
root = OUT
name = f"lf{int(time.time())}"
sets = [f"run.runs_dir={root}", f"run.name={name}", f"transport.router=tcp/127.0.0.1:{free_port()}",
        "scenario.num_vehicles=3", "scenario.horizon=20", "actor.segment_horizon=4", "buffer.batch_sequences=3",
        "algo.hidden=[8, 8]", "metrics.port=0", "run.eval_episodes=2", "run.eval_envs=2"]
config = load_config(None, sets)
cmd = [sys.executable, "-m", "optima.cli", "train", "--budget", "150s"]
for s in sets: cmd += ["--set", s]
launcher = subprocess.Popen(cmd, stdout=open(root / f"{name}.log", "w"), stderr=subprocess.STDOUT)
m = until(lambda: _monitor(config), 120, "router")
assert m.wait_for(lambda mm: learner_version(mm) >= 3, 120)
run_cfg = load_config(str(root / name / "config.yaml"))
keys = KeySpace(name)
cfg = run_cfg
schema, dims = record_schema(cfg), Dims.of(cfg.scenario)
def mutate(valid: bytes) -> bytes:
    kind = rng.integers(3)
    if kind == 0: return rng.bytes(int(rng.integers(0, 600)))
    raw = bytearray(valid)
    for _ in range(int(rng.integers(1, 8))): raw[int(rng.integers(len(raw)))] = int(rng.integers(256))
    return bytes(raw[: int(rng.integers(0, len(raw) + 1))]) if kind == 1 else bytes(raw)
def rejected_locally(check, payload) -> bool:
    try: check(payload); return False
    except WireError: return True
F.H = cfg.actor.segment_horizon; F.RUN = name
seg_valid = F.valid_segment(cfg).SerializeToString()
req_valid = F.valid_request(cfg).SerializeToString()
seg_check = lambda p: parse_segment(decode(messages_pb2.TrajectorySegment, p, cfg.transport.max_message_bytes, name), schema, dims, cfg.actor.segment_horizon, "ppo")
req_check = lambda p: parse_request(p, dims, cfg.transport.max_message_bytes, name)
def baseline(service):
    return sum(s.counters.get("rejected_messages", 0) for s in m.of(service))
before = {s: baseline(s) for s in ("buffer", "inference")}; mon_before = m.rejected
actor = open_session(run_cfg.transport, user="actor")
sent = {"segments": 0, "infer": 0, "episode": 0, "status": 0}
pub = publisher(actor, keys, "segments")
t0 = time.time()
while sent["segments"] < 6000:
    p = mutate(seg_valid)
    if rejected_locally(seg_check, p):
        pub.put(p); sent["segments"] += 1
while sent["infer"] < 2500:
    p = mutate(req_valid)
    if rejected_locally(req_check, p):
        list(actor.get(keys.infer(0), payload=p, timeout=5)); sent["infer"] += 1
epub = publisher(actor, keys, "episode")
for i in range(1000):
    msg = messages_pb2.EpisodeMetrics(header=Sender("actor", name).header(), policy_version=1)
    if i % 2: msg.metrics["success_rate"] = float("nan")
    epub.put(msg.SerializeToString()); sent["episode"] += 1
spub = publisher(actor, keys, "status", service="actor", instance="forged")
for i in range(1000):
    msg = messages_pb2.ServiceStatus(header=Sender("actor", name).header(), state="serving", counters={"samples": float("inf")})
    spub.put(msg.SerializeToString()); sent["status"] += 1
elapsed = time.time() - t0
time.sleep(3)
after = {s: baseline(s) for s in ("buffer", "inference")}
v0 = learner_version(m)
ok = m.wait_for(lambda mm: learner_version(mm) >= v0 + 3, 120)
result = {"sent": sent, "total_sent": sum(sent.values()), "seconds": round(elapsed, 1),
          "buffer_rejected": after["buffer"] - before["buffer"], "inference_rejected": after["inference"] - before["inference"],
          "monitor_rejected": m.rejected - mon_before, "training_continued": ok}
print(json.dumps(result, indent=1))
actor.close(); m.close()
rc = launcher.wait()
result["launcher_rc"] = rc
result["eval_run"] = json.loads((root / name / "eval.json").read_text())["run"]
json.dump(result, open(OUT / "live_fuzz.json", "w"), indent=1)
print("rc", rc)
