"""The transport is closed: a router with the run's credentials and the access rules derived from the topology
admits only known users, and each user may send only what its service sends (real Zenoh on loopback)."""

import threading
import time

import pytest
import zenoh

from optima.config import TransportConfig, load_config
from optima.app.launcher import free_port
from optima.app.monitor import Monitor
from optima.v1 import messages_pb2
from optima.wire.access import generate_credentials
from optima.wire.codec import Sender, encode
from optima.wire.keys import KeySpace, instance_name
from optima.wire.session import open_router, open_session

RUN = "closed"


@pytest.fixture(scope="module")
def transport(tmp_path_factory):
    folder = generate_credentials(tmp_path_factory.mktemp("run") / "credentials")
    transport = TransportConfig(router=f"tcp/127.0.0.1:{free_port()}", credentials=str(folder))
    router = open_router(transport, RUN)
    yield transport
    router.close()


def test_credential_files_are_readable_by_their_owner_only(transport):
    from pathlib import Path

    folder = Path(transport.credentials)
    assert folder.stat().st_mode & 0o777 == 0o700
    assert all(f.stat().st_mode & 0o777 == 0o600 for f in folder.iterdir())


@pytest.mark.parametrize("user, password", [(None, None), ("actor", "not-the-password"), ("stranger", "x")])
def test_a_client_without_the_right_credentials_cannot_connect(transport, user, password):
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", f'["{transport.router}"]')
    if user is not None:
        cfg.insert_json5("transport/auth/usrpwd", f'{{"user": "{user}", "password": "{password}"}}')
    with pytest.raises(zenoh.ZError):
        zenoh.open(cfg)


def delivered(transport, route: str, sender: str, receiver: str, legit: str, **parts) -> bool:
    """Whether a put on `route` by `sender` reaches a subscriber of `receiver` (a probe put by the route's
    legitimate sender afterwards proves the subscription was in place)."""
    keys = KeySpace(RUN)
    key = keys.key(route, **parts)
    got, probe = [], threading.Event()
    rx, tx = open_session(transport, user=receiver), open_session(transport, user=sender)
    try:
        sub = rx.declare_subscriber(key, lambda s: probe.set() if s.payload.to_bytes() == b"probe"
                                    else got.append(s.payload.to_bytes()))
        tx.put(key, b"forged")
        own = open_session(transport, user=legit)
        for _ in range(100):  # until the subscription has propagated
            own.put(key, b"probe")
            if probe.wait(0.05):
                break
        assert probe.is_set(), f"{legit}'s own {route} never arrived"
        tx.put(key, b"forged")
        probe.clear()
        own.put(key, b"probe")
        assert probe.wait(5.0)  # delivered in order after the forged one, had it passed
        own.close()
        sub.undeclare()
        return bool(got)
    finally:
        rx.close()
        tx.close()


def test_only_the_learner_publishes_weights(transport):
    assert not delivered(transport, "weights", sender="actor", receiver="inference", legit="learner")
    assert not delivered(transport, "announce", sender="inference", receiver="buffer", legit="learner")


def test_only_actors_send_segments(transport):
    assert not delivered(transport, "segments", sender="learner", receiver="buffer", legit="actor")


def test_only_the_buffer_answers_batch_requests_and_only_learners_ask(transport):
    keys = KeySpace(RUN)
    forger, learner, buffer = (open_session(transport, user=u) for u in ("actor", "learner", "buffer"))
    try:
        fake = forger.declare_queryable(keys.batch(0), lambda q: (q.reply(q.key_expr, b"forged"), q.drop()))
        assert not [r for r in learner.get(keys.batch(0), timeout=1.0) if r.ok is not None]
        fake.undeclare()
        real = buffer.declare_queryable(keys.batch(0), lambda q: (q.reply(q.key_expr, b"batch"), q.drop()))
        answers = []
        for _ in range(20):  # until the queryable has propagated
            answers = [r.ok.payload.to_bytes() for r in learner.get(keys.batch(0), timeout=1.0) if r.ok is not None]
            if answers:
                break
        assert answers == [b"batch"]
        assert not [r for r in forger.get(keys.batch(0), timeout=1.0) if r.ok is not None]  # nobody takes batches
        assert not [r for r in forger.get(keys.key("weights_latest"), timeout=1.0) if r.ok is not None]
        real.undeclare()
    finally:
        for s in (forger, learner, buffer):
            s.close()


def test_a_service_reports_status_under_its_own_name_only(transport):
    assert not delivered(transport, "status", sender="actor", receiver="launcher", legit="learner",
                         service="learner", instance="learner-0-1")


def test_the_monitor_takes_a_reports_author_from_its_key(transport):
    """An actor may write status/actor/...; a report there that calls itself the learner (or another actor
    instance) is counted as rejected and never becomes the learner's samples or updates; so is the learner's own
    report when it carries a number the telemetry table does not declare for it."""
    import time

    from optima.app.monitor import Monitor
    from optima.config import load_config
    from optima.v1 import messages_pb2
    from optima.wire.codec import Sender, encode

    config = load_config(None, [f"run.name={RUN}", f"transport.router={transport.router}",
                                f"transport.credentials={transport.credentials}"])
    keys, monitor = KeySpace(RUN), Monitor(config)
    actor, learner = open_session(transport, user="actor"), open_session(transport, user="learner")
    try:
        def report(session, key_service, key_instance, sender, **counters):
            msg = messages_pb2.ServiceStatus(header=sender.header(), state="serving", counters=counters)
            session.put(keys.status(key_service, key_instance), encode(msg, 1 << 20))

        forged_learner = Sender("learner", RUN, "learner-0-real")
        honest = Sender("learner", RUN, "learner-0-real")
        other_actor = Sender("actor", RUN, "actor-0-other")
        deadline = time.monotonic() + 10
        while not monitor.of("learner") and time.monotonic() < deadline:  # until the subscription is in place
            report(learner, "learner", honest.instance, honest, samples=100.0, updates=2.0)
            time.sleep(0.05)
        assert monitor.total("learner", "samples") == 100.0
        rejected = monitor.rejected
        report(actor, "actor", "actor-0-mine", forged_learner, samples=1e12, updates=1e9)  # header says learner
        report(actor, "actor", "actor-0-mine", other_actor, agent_steps=1e12)  # header names another instance
        report(learner, "learner", honest.instance, honest, samples=1e12, made_up_total=1.0)  # undeclared name
        report(learner, "learner", honest.instance, honest, samples=1e12, env_steps=1.0)  # the actor's, not its
        assert monitor.wait_for(lambda m: m.rejected >= rejected + 4, timeout=10.0)
        assert monitor.total("learner", "samples") == 100.0 and monitor.largest("learner", "updates") == 2.0
        assert monitor.total("actor", "agent_steps") == 0.0
    finally:
        monitor.close()
        actor.close()
        learner.close()


def test_a_restarted_learner_rank_is_counted_once_in_the_runs_samples(transport):
    """A resumed rank reports the run's total from its checkpoint on, so the run's samples are each rank's newest
    process's report, not the sum over every process that ever reported (a learner killed three times made a
    60-minute soak report 81.5M samples for the 29.2M its checkpoint held); a name without a rank is refused."""
    config = load_config(None, [f"run.name={RUN}", f"transport.router={transport.router}",
                                f"transport.credentials={transport.credentials}"])
    keys, monitor, learner = KeySpace(RUN), Monitor(config), open_session(transport, user="learner")
    try:
        def report(instance: str, samples: float) -> None:
            msg = messages_pb2.ServiceStatus(header=Sender("learner", RUN, instance).header(), state="serving",
                                             counters={"samples": samples, "updates": samples / 10})
            learner.put(keys.status("learner", instance), encode(msg, 1 << 20))

        deadline = time.monotonic() + 10
        while not monitor.of("learner") and time.monotonic() < deadline:  # until the subscription is in place
            report(instance_name("learner", 0, 11, 1), 100.0)
            time.sleep(0.05)
        for instance, samples in ((instance_name("learner", 1, 12, 1), 70.0),  # the other rank
                                  (instance_name("learner", 0, 13, 2), 150.0)):  # rank 0 again, resumed at 100
            report(instance, samples)
        assert monitor.wait_for(lambda m: len(m.of("learner")) == 3, timeout=10.0)
        assert monitor.summary()["samples"] == 220.0 and monitor.total("learner", "samples") == 320.0
        rejected = monitor.rejected
        report("learner-zero", 1e9)
        assert monitor.wait_for(lambda m: m.rejected > rejected, timeout=10.0)
        assert monitor.summary()["samples"] == 220.0
    finally:
        monitor.close()
        learner.close()


def test_a_run_folder_is_its_owners_only(tmp_path):
    """Checkpoints hold the weights the transport hides: the run folder is 0700 (its files unreachable to others)."""
    from optima.app.launcher import LocalDeployment
    from optima.config import load_config

    config = load_config(None, ["run.name=private", f"transport.router=tcp/127.0.0.1:{free_port()}"])
    deployment = LocalDeployment(config, tmp_path / "runs" / "private")
    try:
        assert (tmp_path / "runs" / "private").stat().st_mode & 0o777 == 0o700
    finally:
        deployment.close()
