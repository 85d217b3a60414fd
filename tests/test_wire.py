"""Schema, codec and key space."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from optima.wire.codec import SCHEMA_VERSION, Sender, WireError, array, decode, encode, messages_pb2, tensor
from optima.wire.keys import SERVICES, TOPOLOGY, KeySpace, topology_markdown

ROOT = Path(__file__).resolve().parents[1]


def test_generated_code_is_up_to_date(tmp_path):
    protos = sorted(str(p.relative_to(ROOT / "proto")) for p in (ROOT / "proto").rglob("*.proto"))
    subprocess.run([sys.executable, "-m", "grpc_tools.protoc", "-I", str(ROOT / "proto"), f"--python_out={tmp_path}",
                    f"--pyi_out={tmp_path}", *protos], check=True, cwd=ROOT / "proto")
    generated = sorted(tmp_path.rglob("*_pb2.py*"))
    assert generated
    for path in generated:
        committed = ROOT / path.relative_to(tmp_path)
        assert committed.exists(), f"{committed} is not committed"
        assert committed.read_text() == path.read_text(), f"{committed} differs from regenerated code"


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int64, np.int32, np.bool_, np.uint8])
def test_tensor_round_trip(dtype):
    a = (np.arange(24).reshape(2, 3, 4) % 3).astype(dtype)
    b = array(tensor(a), dtype=dtype, ndim=3)
    assert b.dtype == np.dtype(dtype) and b.shape == a.shape
    np.testing.assert_array_equal(a, b)


def test_tensor_byte_count_is_checked():
    t = tensor(np.zeros((2, 3), np.float32))
    t.shape[:] = [2, 4]
    with pytest.raises(WireError, match="do not fit shape"):
        array(t)
    with pytest.raises(WireError, match="expected 3 dimensions"):
        array(tensor(np.zeros((2, 3), np.float32)), ndim=3)
    with pytest.raises(WireError, match="expected float32"):
        array(tensor(np.zeros(3, np.float64)), dtype=np.float32)


def status(sender, **kw):
    return messages_pb2.ServiceStatus(header=sender.header(), state="serving", **kw)


def test_decode_checks_size_parse_schema_and_run():
    sender = Sender("buffer", "run1")
    good = encode(status(sender), 1 << 20)
    msg = decode(messages_pb2.ServiceStatus, good, 1 << 20, "run1")
    assert msg.header.schema_version == SCHEMA_VERSION and msg.header.sequence == 0
    assert decode(messages_pb2.ServiceStatus, encode(status(sender), 1 << 20), 1 << 20).header.sequence == 1
    with pytest.raises(WireError) as err:
        decode(messages_pb2.ServiceStatus, good, 4, "run1")
    assert err.value.reason == "too_large"
    with pytest.raises(WireError) as err:
        decode(messages_pb2.ServiceStatus, b"\xff\xff\xff garbage", 1 << 20)
    assert err.value.reason == "malformed"
    with pytest.raises(WireError) as err:
        decode(messages_pb2.ServiceStatus, messages_pb2.ServiceStatus(state="x").SerializeToString(), 1 << 20)
    assert err.value.reason == "malformed"  # no header
    old = status(sender)
    old.header.schema_version = SCHEMA_VERSION + 1
    with pytest.raises(WireError) as err:
        decode(messages_pb2.ServiceStatus, old.SerializeToString(), 1 << 20)
    assert err.value.reason == "schema_version"
    with pytest.raises(WireError) as err:
        decode(messages_pb2.ServiceStatus, good, 1 << 20, "other-run")
    assert err.value.reason == "wrong_run"


def test_encode_refuses_oversized_messages():
    with pytest.raises(ValueError, match="max_message_bytes"):
        encode(messages_pb2.WeightsBlob(safetensors=b"x" * 2000), 1024)


def test_key_space():
    keys = KeySpace("run-1")
    assert keys.infer(2) == "optima/run-1/infer/2"
    assert keys.key("infer") == "optima/run-1/infer/*"  # a part left out is a wildcard
    assert keys.index_of(keys.alive("inference", 3, "inference-3-99")) == 3
    assert keys.status("buffer", "b-1").startswith(keys.root + "/status/buffer/")
    assert keys.key("status", service="buffer") == "optima/run-1/status/buffer/*"
    with pytest.raises(ValueError, match="run id"):
        KeySpace("bad/run")
    with pytest.raises(ValueError, match="unknown service"):
        keys.status("trainer", "x")


def test_docs_show_the_topology_table_as_declared():
    """docs/training.md carries the table generated from optima/wire/keys.py, so the two cannot drift."""
    assert topology_markdown() in (ROOT / "docs" / "training.md").read_text()


def test_no_service_spells_a_key_expression():
    """Services name routes of the table (`keys.key("segments")`); no string of theirs is a key expression."""
    import ast

    chunks = {"/" + route.pattern.split("/")[0] for route in TOPOLOGY}
    for path in sorted((ROOT / "services").rglob("*.py")) + [ROOT / "optima" / "app" / "launcher.py"]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and "\n" not in node.value:
                text = node.value
                assert not text.startswith("optima/") and not any(c in text for c in chunks), \
                    f"{path} spells a key expression: {text!r}"


def test_docs_show_the_telemetry_table_as_declared():
    """docs/training.md carries the table generated from optima/wire/telemetry.py."""
    from optima.wire.telemetry import telemetry_markdown

    assert telemetry_markdown() in (ROOT / "docs" / "training.md").read_text()


def test_a_service_publishes_declared_telemetry_only_and_prometheus_reads_the_table():
    """publish_status refuses a name the table does not declare for the service (the actor's env_steps from a
    learner, a made-up one); what it publishes, /metrics exports as the table's kind says."""
    import prometheus_client as prom
    import zenoh

    from optima.config import load_config
    from optima.runtime import ServiceContext

    config = load_config(None, ["run.name=telemetry"])
    session = zenoh.open(zenoh.Config.from_json5('{mode: "peer", listen: {endpoints: []}, '
                                                 'scouting: {multicast: {enabled: false}}}'))
    try:
        ctx = ServiceContext(config=config, session=session, service="learner", index=0,
                             sender=Sender("learner", "telemetry", "learner-0-t"), keys=KeySpace("telemetry"))
        for wrong in ({"env_steps": 1.0}, {"updates": 1.0, "made_up": 2.0}):
            with pytest.raises(ValueError, match="does not declare"):
                ctx.publish_status("serving", wrong)
        ctx.publish_status("serving", {"updates": 3.0, "policy_version": 7.0, "loss_policy_loss": -0.5,
                                       "cpu_s_update": 1.5})
        text = prom.generate_latest(ctx.registry).decode()
        for line in ("optima_learner_updates_total 3.0", "optima_learner_policy_version 7.0",
                     "optima_learner_loss_policy_loss -0.5", "optima_learner_cpu_s_update_total 1.5",
                     "optima_learner_rejected_messages_total 0.0"):
            assert line in text.splitlines(), (line, text)
        ctx.every(0.01, lambda: ctx.publish_status("serving", {"made_up": 1.0}))  # a bug stops the service, loudly
        assert ctx.stop.wait(5.0) and "does not declare: ['made_up']" in ctx.failure, ctx.failure
    finally:
        session.close()


def test_every_number_the_readers_name_is_declared():
    """The launcher, the training display, the benches and the tools read status numbers by name; each name
    they spell must be one the table declares (for the service named beside it, where one is)."""
    import ast

    from optima.wire.telemetry import TELEMETRY, declared

    readers = [*(ROOT / "optima" / "app").glob("*.py"), *(ROOT / "optima" / "experiments").glob("*.py"),
               *(ROOT / "tools").glob("*.py")]
    seen, wrong = 0, []
    for path in readers:
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.Call, ast.Subscript, ast.Compare, ast.Tuple)):
                continue
            if isinstance(node, ast.Tuple) and len(node.elts) == 2 and all(
                    isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.elts):
                service, name = (e.value for e in node.elts)  # ("learner", "update_s") pairs
                if service in SERVICES and name not in SERVICES:
                    seen += 1
                    if declared(service, name) is None:
                        wrong.append((path.name, service, name))
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and len(node.args) >= 2 \
                    and node.func.attr in ("total", "largest") and all(
                        isinstance(a, ast.Constant) for a in node.args[:2]):
                seen += 1
                if declared(node.args[0].value, node.args[1].value) is None:
                    wrong.append((path.name, node.args[0].value, node.args[1].value))
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get" \
                    and isinstance(node.func.value, ast.Attribute) and node.func.value.attr == "counters" \
                    and node.args and isinstance(node.args[0], ast.Constant):
                seen += 1
                if not any(m.matches(node.args[0].value) for m in TELEMETRY):
                    wrong.append((path.name, "?", node.args[0].value))
    assert seen >= 10 and not wrong, (seen, wrong)  # the launcher's totals are RUN_VIEW's, checked on import


def test_tensorboard_and_the_run_totals_read_the_table():
    """The learner plots what its rows mark for the board (a family's member under the family), nothing
    undeclared or unmarked; every run total names declared telemetry and carries its unit."""
    from optima.wire.telemetry import RUN_VIEW, board_scalars, declared

    counters = {"loss_policy_loss": 0.5, "mean_version_gap": 1.5, "policy_version": 7.0, "update_s": 3.0,
                "made_up": 1.0}
    assert dict(board_scalars("learner", counters)) == {
        "learner/loss/policy_loss": 0.5, "learner/mean_version_gap": 1.5, "learner/policy_version": 7.0}
    assert dict(board_scalars("actor", {"env_steps": 1.0})) == {}
    assert len({t.key for t in RUN_VIEW}) == len(RUN_VIEW)
    for total in RUN_VIEW:
        assert declared(total.service, total.name) is not None and total.unit
