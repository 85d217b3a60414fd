"""The one table of telemetry: every number a service reports in its `ServiceStatus.counters`, with the
services that produce it, whether it is a counter (only grows, summed over a service's instances) or a gauge
(a level), and its unit.

Everything else derives from it: a service publishes through `ServiceContext.publish_status`, which refuses a
name it does not declare for that service; each service's Prometheus endpoint exports the declared numbers of
its latest status (`optima_<service>_<name>`, a counter with `_total`); the launcher's monitor counts a status
that carries an undeclared name as rejected; a row marked `board` is plotted in TensorBoard by its producer
(`board_scalars`); and docs/training.md carries the table generated from it (`telemetry_markdown`). A name
ending in `*` declares a family (`loss_*`: one per loss part the algorithm reports; `cpu_s_*`: one per
clocked loop phase).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from optima.wire.keys import SERVICES

COUNTER, GAUGE = "counter", "gauge"
EVERY = tuple(s for s in SERVICES if s != "launcher")  # what every service reports through its context


@dataclass(frozen=True)
class Metric:
    name: str
    producers: tuple[str, ...]
    kind: Literal["counter", "gauge"]
    unit: str
    help: str
    board: bool = False  # plotted in TensorBoard by its producer, against samples consumed

    def matches(self, name: str) -> bool:
        return name.startswith(self.name[:-1]) if self.name.endswith("*") else name == self.name


def _m(name: str, producers: str | tuple[str, ...], kind: str, unit: str, help: str, board: bool = False) -> Metric:
    return Metric(name, (producers,) if isinstance(producers, str) else producers, kind, unit, help, board)


TELEMETRY: tuple[Metric, ...] = (
    # every service (runtime.ServiceContext, runtime.PhaseClock)
    _m("rejected_messages", EVERY, COUNTER, "messages", "received messages dropped by checked decoding"),
    _m("metrics_port", EVERY, GAUGE, "port", "the HTTP port of /metrics and the probes (when one is served)"),
    _m("cpu_s_*", EVERY, COUNTER, "CPU-s", "CPU-seconds of the main loop's thread in the named phase"),
    # actor
    _m("env_steps", "actor", COUNTER, "env-steps", "environment steps taken"),
    _m("agent_steps", "actor", COUNTER, "agent-steps", "agent-steps generated (acting vehicles)"),
    _m("segments_published", "actor", COUNTER, "segments", "trajectory segments sent to the buffer"),
    _m("sequences_published", "actor", COUNTER, "sequences", "agent-sequences in those segments"),
    _m("segment_bytes", "actor", COUNTER, "bytes", "encoded bytes of those segments"),
    _m("episodes", "actor", COUNTER, "episodes", "scene-episodes finished"),
    _m("inference_errors", "actor", COUNTER, "requests", "inference requests that failed or timed out"),
    _m("failovers", "actor", COUNTER, "switches", "switches to another inference replica"),
    _m("segments_resent", "actor", COUNTER, "segments",
       "segments sent again to a successor buffer, which its predecessor had not taken"),
    _m("segments_unacknowledged", "actor", COUNTER, "segments",
       "segments sent that the buffer never took, given up after a long stall"),
    _m("rpc_p50_ms", "actor", GAUGE, "ms", "median inference round trip over the recent requests"),
    _m("rpc_p99_ms", "actor", GAUGE, "ms", "99th-percentile inference round trip over the recent requests"),
    _m("policy_version", ("actor", "inference", "learner"), GAUGE, "version",
       "actor: version of the latest action reply; inference: version in use; learner: latest published", board=True),
    # inference
    _m("requests", "inference", COUNTER, "requests", "observation batches answered"),
    _m("batches", "inference", COUNTER, "passes", "forward passes (each answers one or more requests)"),
    _m("swaps", "inference", COUNTER, "swaps", "policy weights swapped in"),
    _m("weights_not_newer", ("inference", "buffer"), COUNTER, "blobs",
       "weights received that were not newer than in use (the buffer's: its critic's, PPO)"),
    _m("partner_rows", "inference", COUNTER, "rows", "vehicle rows answered by inference.partners' policies"),
    # buffer (its own, then its store's: optima/algos/ppo/store.py, optima/algos/replay.py)
    _m("batch_bytes", "buffer", COUNTER, "bytes", "encoded bytes of the training batches served"),
    _m("state_restored", "buffer", GAUGE, "flag", "1 when this start restored the saved buffer state"),
    _m("sequences_lost", "buffer", COUNTER, "sequences", "queued agent-sequences lost to buffer restarts"),
    _m("agent_steps_lost", "buffer", COUNTER, "agent-steps", "queued agent-steps lost to buffer restarts"),
    _m("sequences_recovered", "buffer", GAUGE, "sequences",
       "agent-sequences this buffer stored again from the journal of the one before it"),
    _m("agent_steps_recovered", "buffer", GAUGE, "agent-steps",
       "agent-steps this buffer stored again from the journal of the one before it"),
    _m("discarded_fraction", "buffer", GAUGE, "fraction", "agent-steps received that were too stale to serve"),
    _m("learner_version", "buffer", GAUGE, "version", "latest learner version announced to the buffer"),
    _m("critic_version", "buffer", GAUGE, "version",
       "version of the weights PPO's buffer values segments with (-1: none yet, no batch served)"),
    _m("accepting", "buffer", GAUGE, "flag", "1 while actors may send segments (the flow flag)"),
    _m("segments_received", "buffer", COUNTER, "segments", "segments accepted"),
    _m("sequences_received", "buffer", COUNTER, "sequences", "on-policy: agent-sequences accepted"),
    _m("sequences_served", "buffer", COUNTER, "sequences", "on-policy: agent-sequences served to learners"),
    _m("sequences_discarded", "buffer", COUNTER, "sequences", "on-policy: agent-sequences over the version gap"),
    _m("sequences_queued", "buffer", GAUGE, "sequences", "on-policy: agent-sequences waiting to be served"),
    _m("agent_steps_received", "buffer", COUNTER, "agent-steps", "agent-steps accepted"),
    _m("agent_steps_served", "buffer", COUNTER, "agent-steps", "agent-steps served to learners"),
    _m("agent_steps_discarded", "buffer", COUNTER, "agent-steps", "on-policy: agent-steps over the version gap"),
    _m("agent_steps_stored", "buffer", GAUGE, "agent-steps", "replay: agent-steps held"),
    _m("agent_steps_evicted", "buffer", COUNTER, "agent-steps", "replay: agent-steps evicted past capacity"),
    _m("batches_served", "buffer", COUNTER, "batches", "training batches served"),
    _m("env_rows_served", "buffer", COUNTER, "rows", "environment rows carried by those batches"),
    # learner
    _m("updates", "learner", COUNTER, "updates", "updates applied (the run's total, over restarts)"),
    _m("samples", "learner", COUNTER, "agent-steps", "agent-steps this rank trained on (the run's total over "
       "its restarts: a resumed rank starts from its checkpoint's)"),
    _m("mean_version_gap", "learner", GAUGE, "versions", "mean policy-version gap of the latest batch", board=True),
    _m("version_gap_sum", "learner", COUNTER, "version x agent-steps", "gap summed per sample (a window's mean)"),
    _m("updates_lost", "learner", COUNTER, "updates", "updates lost to learner restarts (not checkpointed)"),
    _m("batch_wait_s", "learner", COUNTER, "s", "wall time waiting for batches"),
    _m("update_s", "learner", COUNTER, "s", "wall time in updates"),
    _m("weights_checksum", "learner", GAUGE, "sum |w|", "sum of the policy's absolute weights (moves per update)"),
    _m("loss_*", "learner", GAUGE, "(per part)", "the algorithm's loss parts and statistics of the latest update",
       board=True),
)


def declared(service: str, name: str) -> Metric | None:
    """The row declaring `name` for `service`, or None."""
    return next((m for m in TELEMETRY if service in m.producers and m.matches(name)), None)


def undeclared(service: str, names) -> list[str]:
    """The names a status of `service` may not carry."""
    return sorted(n for n in names if declared(service, n) is None)


def board_scalars(service: str, counters: dict[str, float]):
    """(TensorBoard tag, value) for each number in a status of `service` that its row marks for the board:
    `<service>/<name>`, a family's member as `<service>/<family>/<member>` (learner/loss/policy_loss)."""
    for name, value in counters.items():
        metric = declared(service, name)
        if metric is not None and metric.board:
            family = metric.name[:-1]
            tag = f"{family.rstrip('_')}/{name[len(family):]}" if metric.name.endswith("*") else name
            yield f"{service}/{tag}", value


@dataclass(frozen=True)
class Total:
    """One of the run's numbers, read from the services' latest reports (the launcher's summary, curves.csv,
    run.json and eval.json's `run`)."""
    key: str  # its name there
    service: str
    name: str  # the telemetry it reads, declared for that service
    over: Literal["sum", "largest", "ranks"]  # over the service's processes: every one that reported (a
    # restarted one keeps its last report), the largest, or the sum over its ranks of each one's newest process
    # (for a number a restarted process resumes from its checkpoint rather than from 0)

    @property
    def unit(self) -> str:
        return declared(self.service, self.name).unit


RUN_VIEW: tuple[Total, ...] = (
    Total("samples", "learner", "samples", "ranks"),
    Total("generated", "actor", "agent_steps", "sum"),
    Total("updates", "learner", "updates", "largest"),
    Total("version_gap", "learner", "mean_version_gap", "largest"),
    Total("discarded", "buffer", "discarded_fraction", "largest"),
    # cumulative over restarts: each learner and buffer reports the total its run folder holds
    Total("updates_lost", "learner", "updates_lost", "largest"),
    Total("sequences_lost", "buffer", "sequences_lost", "largest"),
    Total("agent_steps_lost", "buffer", "agent_steps_lost", "largest"),
)
if any(declared(t.service, t.name) is None for t in RUN_VIEW):  # a typo here must not read a silent zero
    raise ImportError(f"RUN_VIEW reads undeclared telemetry: "
                      f"{[t.name for t in RUN_VIEW if declared(t.service, t.name) is None]}")


def telemetry_markdown() -> str:
    """The table for docs/training.md (a test keeps the document equal to it)."""
    rows = ["| name | producer | kind | unit | TensorBoard | what |", "|---|---|---|---|---|---|"]
    for m in TELEMETRY:
        producers = "every service" if m.producers == EVERY else ", ".join(m.producers)
        board = "yes" if m.board else ""
        rows.append(f"| `{m.name}` | {producers} | {m.kind} | {m.unit} | {board} | {m.help} |")
    return "\n".join(rows) + "\n"
