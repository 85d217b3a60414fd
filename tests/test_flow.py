"""Flow control between actors and the buffer over a real Zenoh session: an actor holds at most its window of
segments in the buffer's intake, however late the buffer's 'wait' reaches it (before: an actor outran the flag
while the buffer's loop was starved of CPU, and the intake dropped honest segments); a successor buffer is sent
again what its predecessor had not taken."""

from __future__ import annotations

import threading
import time

import zenoh

from optima.config import OptimaConfig, from_dict
from optima.runtime import ServiceContext
from optima.services.actor.main import Backpressure
from optima.services.buffer.main import Buffer
from optima.wire.codec import Sender, encode
from optima.wire.keys import FLOW_WINDOW, KeySpace, publisher
from test_fuzz import H, MAX, RUN, valid_segment

ENVS, BOUNDARIES = 2, 3 * FLOW_WINDOW


def config(tmp_path) -> OptimaConfig:
    return from_dict(OptimaConfig, {
        "scenario": {"num_vehicles": 3, "horizon": 20}, "algo": {"name": "ppo", "hidden": [8, 8]},
        "actor": {"segment_horizon": H, "num_envs": ENVS}, "buffer": {"batch_sequences": 1000},
        "run": {"name": RUN, "runs_dir": str(tmp_path)}, "transport": {"max_message_bytes": MAX}})


def context(cfg: OptimaConfig, session, service: str, instance: str) -> ServiceContext:
    return ServiceContext(config=cfg, session=session, service=service, index=0,
                          sender=Sender(service, RUN, instance), keys=KeySpace(RUN))


def until(condition, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()


class HonestActor:
    """What the actor's loop does at its segment boundaries: wait on the flow, then one segment per environment."""

    def __init__(self, cfg: OptimaConfig, session):
        self.ctx = context(cfg, session, "actor", "actor-0-t")
        self.counters = {"segments_resent": 0.0, "segments_unacknowledged": 0.0}
        self.segments = publisher(session, self.ctx.keys, "segments")
        self.flow = Backpressure(self.ctx.sender.instance, FLOW_WINDOW * ENVS, self.counters, self.segments.put)
        self.subscriber = session.declare_subscriber(self.ctx.keys.key("flow"),
                                                     lambda s: self.flow.on_flow(self.ctx, s))
        self.message, self.boundaries = valid_segment(cfg), 0
        self.thread = threading.Thread(target=self.run, daemon=True)

    def run(self) -> None:
        for _ in range(BOUNDARIES):
            self.flow.wait(self.ctx)
            if self.ctx.stop.is_set():
                return
            for _ in range(ENVS):
                header = self.ctx.sender.header()
                self.message.header.CopyFrom(header)
                self.flow.send(header.sequence, encode(self.message, MAX))
            self.boundaries += 1


def buffer_on(cfg: OptimaConfig, session, instance: str) -> Buffer:
    buffer = Buffer(cfg, context(cfg, session, "buffer", instance))
    buffer.subscriber = session.declare_subscriber(buffer.ctx.keys.key("segments"), buffer.on_segment)
    buffer.flow.wait_at = 1 << 30  # its 'wait' has not reached the actor yet: only the window holds it
    return buffer


def test_an_actor_never_outruns_a_starved_buffer(tmp_path):
    cfg = config(tmp_path)
    session = zenoh.open(zenoh.Config.from_json5('{mode: "peer", listen: {endpoints: []}, '
                                                 'scouting: {multicast: {enabled: false}}}'))
    try:
        buffer, actor = buffer_on(cfg, session, "buffer-0-t"), HonestActor(cfg, session)
        buffer.publish()  # accepting, nothing taken yet
        assert until(lambda: actor.flow.accepting)
        actor.thread.start()
        time.sleep(1.0)  # the buffer's loop is starved: it takes nothing
        assert actor.boundaries == FLOW_WINDOW and buffer.work.pending_segments == FLOW_WINDOW * ENVS

        def received() -> float:
            return buffer.store.counters["segments_received"]

        # the actor's last boundary can end with its segments still in Zenoh's delivery: wait on what arrived
        sent, deadline = BOUNDARIES * ENVS, time.monotonic() + 30
        while (actor.boundaries < BOUNDARIES or received() < sent) and time.monotonic() < deadline:
            buffer.step(timeout=0.05)  # the loop runs again: what it takes, the flag acknowledges
        assert actor.boundaries == BOUNDARIES and buffer.work.dropped == 0 and buffer.ctx.rejections.total == 0
        assert received() == sent and buffer.work.pending_segments == 0

        cfg = config(tmp_path / "another-run")  # not the first buffer's successor: its journal is not this run's
        first, actor = buffer_on(cfg, session, "buffer-1-t"), HonestActor(cfg, session)
        actor.thread.start()
        first.publish()
        assert until(lambda: actor.boundaries == FLOW_WINDOW)
        time.sleep(0.3)  # held at its window: the first buffer took nothing, then it is gone
        assert actor.boundaries == FLOW_WINDOW
        successor = buffer_on(cfg, session, "buffer-2-t")
        successor.publish()  # another instance: the window is sent again, headers unchanged
        assert until(lambda: successor.work.pending_segments == FLOW_WINDOW * ENVS)
        # counted once the resend loop is done, which can be after the successor has them all
        assert until(lambda: actor.counters["segments_resent"] == FLOW_WINDOW * ENVS)
        assert actor.boundaries == FLOW_WINDOW
        deadline = time.monotonic() + 30
        while actor.boundaries < 2 * FLOW_WINDOW and time.monotonic() < deadline:
            successor.step(timeout=0.05)  # what it takes, it acknowledges: the actor goes on
        assert actor.boundaries >= 2 * FLOW_WINDOW and actor.counters["segments_unacknowledged"] == 0
        assert successor.work.dropped == 0 and successor.ctx.rejections.total == 0
        actor.ctx.stop.set()
        actor.thread.join(timeout=10)
    finally:
        session.close()
