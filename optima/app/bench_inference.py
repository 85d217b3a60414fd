"""`optima bench inference`: one actor request of E environments x N vehicles, and where its round trip goes.

Two measurements on the configured scenario and policy, one thread each:
- the parts in this process: the forward pass, and encoding and checking the request and the reply, with the
  functions the actor and the inference service use;
- the round trip through a real router and a real inference process, with this process as the only actor and as
  the learner that serves the first weights, on an otherwise idle machine. What the round trip adds to the parts
  is the transport (two hops through the router each way) and the scheduling of three processes.
The same round trip while training runs on shared cores is `optima bench pipeline`'s rpc_p50_ms / rpc_p99_ms.
"""

from __future__ import annotations

import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from optima.algos import make_policy, policy_outputs, serving_precision
from optima.algos.schema import Dims
from optima.app.launcher import LocalDeployment, free_port
from optima.config import OptimaConfig
from optima.rl.nets import matmul_precision
from optima.services.actor.main import expected_outputs, observation_request, parse_reply
from optima.services.inference.main import batch_rows, forward, parse_request, replies
from optima.sim.core import IntersectionVecEnv
from optima.weights import weights_messages
from optima.wire.codec import Sender, VersionGate, encode
from optima.wire.keys import KeySpace, every_reply
from optima.wire.session import open_session

PARTS = ("encode_request", "check_request", "forward", "encode_reply", "check_reply")


class Scenes:
    """Observations of the configured actor's environments under random actions, one step per request."""

    def __init__(self, config: OptimaConfig, seed: int = 0):
        self.env = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs)
        self.res = self.env.reset(seed=seed)
        self.rng = np.random.default_rng(seed)

    def next(self):
        res = self.res
        self.res = self.env.step(self.rng.uniform(-1, 1, (*res.active.shape, 2)))
        return res


def in_process_parts(config: OptimaConfig, requests: int = 200) -> dict[str, float]:
    """Median milliseconds of each part of one request's life outside the transport."""
    torch.set_num_threads(1)
    policy = make_policy(config).eval()
    cpu = torch.device("cpu")
    precision = serving_precision(config, cpu)
    dims, limit, run = Dims.of(config.scenario), config.transport.max_message_bytes, config.run.name
    actor, inference = Sender("actor", run), Sender("inference", run)
    scenes, times, outputs = Scenes(config), {part: [] for part in PARTS}, policy_outputs(config)
    for _ in range(requests):
        res = scenes.next()
        t0 = time.perf_counter()
        payload = observation_request(actor.header(), res, limit)
        t1 = time.perf_counter()
        request = parse_request(payload, dims, limit, run)
        t2 = time.perf_counter()
        rows, layouts, who = batch_rows([request.arrays], "cpu")
        with matmul_precision(precision, cpu):
            computed = forward([policy], rows, who)
        t3 = time.perf_counter()
        (answer,) = replies(inference, 0, computed, layouts, limit)
        t4 = time.perf_counter()
        parse_reply(config, answer, expected_outputs(res, outputs), VersionGate(config.transport.max_version_jump,
                                                                                 "reply"))
        t5 = time.perf_counter()
        for part, seconds in zip(PARTS, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
            times[part].append(seconds)
    return {f"{part}_ms": 1000 * statistics.median(values) for part, values in times.items()}


def round_trips(config: OptimaConfig, seconds: float, console: Console) -> dict[str, float]:
    """Round trips of one actor's requests through a real router and a real inference process."""
    runs = Path(tempfile.mkdtemp(prefix="optima-bench-inference-"))
    config = dataclasses.replace(
        config, transport=dataclasses.replace(config.transport, router=f"tcp/127.0.0.1:{free_port()}"),
        inference=dataclasses.replace(config.inference, replicas=1),
        run=dataclasses.replace(config.run, name="bench", runs_dir=str(runs)),
        metrics=dataclasses.replace(config.metrics, port=0))
    deployment = LocalDeployment(config, runs / "bench")
    config, keys = deployment.config, KeySpace("bench")
    blob, _ = weights_messages(make_policy(config), 0, Sender("learner", "bench"), config.algo.name)
    weights = encode(blob, config.transport.max_message_bytes)
    learner = open_session(config.transport, user="learner")
    actor = open_session(config.transport, user="actor")
    try:
        served = learner.declare_queryable(keys.key("weights_latest"), lambda q: (q.reply(q.key_expr, weights),
                                                                                  q.drop()))
        deployment.spawn("inference", 0)
        sender, scenes, outputs = Sender("actor", "bench"), Scenes(config), policy_outputs(config)
        versions = VersionGate(config.transport.max_version_jump, "reply")

        def ask(res) -> bool:
            payload = observation_request(sender.header(), res, config.transport.max_message_bytes)
            for reply in actor.get(keys.infer(0), payload=payload, timeout=config.transport.query_timeout_s,
                                   consolidation=every_reply()):
                if reply.ok is not None:
                    parse_reply(config, reply.ok.payload.to_bytes(), expected_outputs(res, outputs), versions)
                    return True
            return False

        deadline = time.monotonic() + 300
        while not ask(scenes.next()):  # the replica starts, fetches the weights, then answers
            if time.monotonic() > deadline or not deployment.processes[("inference", 0)].running:
                raise RuntimeError(f"the inference replica did not answer; its log: {runs / 'bench' / 'logs'}")
        for _ in range(20):  # warm-up
            ask(scenes.next())
        console.print(f"measuring {seconds:.0f} s of round trips")
        latencies, stop = [], time.perf_counter() + seconds
        while time.perf_counter() < stop:
            res = scenes.next()  # the next observations are ready before the clock starts, as in the actor
            started = time.perf_counter()
            if not ask(res):
                raise RuntimeError("the inference replica stopped answering")
            latencies.append(time.perf_counter() - started)
        served.undeclare()
    finally:
        actor.close()
        learner.close()
        deployment.close()
    p50, p99 = (1000 * float(q) for q in np.percentile(latencies, [50, 99]))
    return {"round_trip_p50_ms": p50, "round_trip_p99_ms": p99, "round_trips": len(latencies)}


def bench_inference(config: OptimaConfig, seconds: float = 10.0, console: Console | None = None) -> dict:
    console = console or Console(stderr=True)
    parts = in_process_parts(config)
    trips = round_trips(config, seconds, console)
    in_process = sum(parts.values())
    result = {**parts, "in_process_ms": in_process, **trips,
              "transport_and_scheduling_p50_ms": trips["round_trip_p50_ms"] - in_process,
              "config": {"envs": config.actor.num_envs, "vehicles": config.scenario.num_vehicles,
                         "algo": config.algo.name, "policy": config.algo.policy, "hidden": list(config.algo.hidden),
                         "threads": config.inference.threads, "seconds": seconds}}
    table = Table(title=f"one request of {config.actor.num_envs} environments x {config.scenario.num_vehicles} "
                        "vehicles, idle machine")
    table.add_column("part")
    table.add_column("ms", justify="right")
    for part in PARTS:
        table.add_row(part.replace("_", " ") + " (median)", f"{parts[f'{part}_ms']:.3f}")
    table.add_row("in this process, together", f"{in_process:.3f}")
    table.add_row("round trip p50 (router + inference process)", f"{trips['round_trip_p50_ms']:.3f}")
    table.add_row("round trip p99", f"{trips['round_trip_p99_ms']:.3f}")
    table.add_row("transport and scheduling (p50 - parts)", f"{result['transport_and_scheduling_p50_ms']:.3f}")
    console.print(table)
    return result
