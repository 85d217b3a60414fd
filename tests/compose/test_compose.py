"""The compose deployment for real (`make test-compose`): build the image, bring up the `local` profile, see
every service healthy and training, lose an actor, restart the learner, bring it all down; then the `split`
profile (the paper's 2 inference replicas and 2 learner ranks), both ranks updating and both replicas answering.

Needs a container engine: a working Docker engine, else podman + podman-compose, which
../shared/tools/container-engine.sh sets up on these machines (run here when podman is missing). Without one the
test skips loudly; with OPTIMA_REQUIRE_CONTAINERS=1 (set by .ci/run) it fails instead.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "deploy" / "compose.yaml"
IMAGE = "localhost/optima:latest"
PROJECT = f"optima-test-{os.getpid()}"
REPORT = ROOT / "runs" / "test-compose.json"
BUILD_DISK_BYTES = 5 * 2**30  # the build peaked 4.2 GB above its start (podman, overlay), the image is 1.7 GB
BATCH_AGENT_STEPS = 64 * 128  # buffer.batch_sequences x actor.segment_horizon of optima/configs/local.yaml


def _setup_script() -> Path | None:
    for candidate in (os.environ.get("OPTIMA_CONTAINER_SETUP"), ROOT.parent / "shared/tools/container-engine.sh",
                      Path("/work/shared/tools/container-engine.sh")):
        if candidate and Path(candidate).is_file():
            return Path(candidate)
    return None


def _unavailable(why: str):
    message = f"NO CONTAINER ENGINE: {why}; the compose deployment was NOT tested"
    if os.environ.get("OPTIMA_REQUIRE_CONTAINERS") == "1":
        pytest.fail(message)
    print(f"\n{'!' * 100}\n{message}\n{'!' * 100}", file=sys.stderr)
    pytest.skip(message)


class Engine:
    """docker + docker compose, or podman + podman-compose, behind the few verbs the test needs."""

    def __init__(self):
        if shutil.which("docker") and subprocess.run(["docker", "info"], capture_output=True).returncode == 0:
            self.cli, self.compose = ["docker"], ["docker", "compose"]
            return
        local = Path.home() / ".local/container-engine/bin"
        os.environ["PATH"] = f"{local}:{os.environ['PATH']}"
        if not (shutil.which("podman") and shutil.which("podman-compose")) or subprocess.run(
                ["podman", "image", "exists", "docker.io/library/python:3.11-slim"]).returncode != 0:
            script = _setup_script()
            if script is None:
                _unavailable("no docker engine, no podman, and no container-engine.sh to set podman up")
            done = subprocess.run(["bash", str(script)], capture_output=True, text=True, timeout=900)
            if done.returncode != 0:
                _unavailable(f"{script} failed: {done.stderr.strip().splitlines()[-1:]}")
        self.cli, self.compose = ["podman"], ["podman-compose"]

    def storage(self) -> Path:
        """The folder the engine keeps its images in."""
        query = (["podman", "info", "--format", "{{.Store.GraphRoot}}"] if self.cli == ["podman"]
                 else ["docker", "info", "--format", "{{.DockerRootDir}}"])
        folder = Path(self.run(*query).stdout.strip())
        while not folder.exists():  # a root the engine has not made yet lies on its parent's disk
            folder = folder.parent
        return folder

    def run(self, *args: str, timeout: float = 600, check: bool = True) -> subprocess.CompletedProcess:
        done = subprocess.run(list(args), capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                              env={**os.environ, "OPTIMA_IMAGE": IMAGE})
        if check and done.returncode != 0:
            raise AssertionError(f"{' '.join(args)} exited {done.returncode}:\n{done.stdout[-3000:]}\n"
                                 f"{done.stderr[-3000:]}")
        return done

    def up(self, *args: str, profile: str = "local") -> None:
        self.run(*self.compose, "-p", PROJECT, "-f", str(COMPOSE), "--profile", profile, "up", "-d", *args)

    def down(self, profile: str) -> None:
        """Every container of the profile and the project's volumes (runs, secrets) gone."""
        self.run(*self.compose, "-p", PROJECT, "-f", str(COMPOSE), "--profile", profile, "down", "-v", check=False,
                 timeout=300)

    def containers(self, service: str, all_states: bool = True) -> list[str]:
        out = self.run(*self.cli, "ps", *(["-a"] if all_states else []), "--format", "{{.Names}}",
                       "--filter", f"label=com.docker.compose.project={PROJECT}",
                       "--filter", f"label=com.docker.compose.service={service}").stdout.split()
        return sorted(out)

    def healthy(self, container: str) -> bool:
        if self.cli == ["podman"]:  # podman runs healthchecks from systemd timers, absent here: run it
            return self.run("podman", "healthcheck", "run", container, check=False, timeout=60).returncode == 0
        state = self.run("docker", "inspect", "--format", "{{.State.Health.Status}}", container).stdout
        return state.strip() == "healthy"

    def state(self, container: str) -> tuple[str, int]:
        out = self.run(*self.cli, "inspect", "--format", "{{.State.Status}} {{.RestartCount}}", container).stdout
        status, restarts = out.split()
        return status, int(restarts)

    def python(self, container: str, code: str, check: bool = True) -> str:
        return self.run(*self.cli, "exec", container, "python", "-c", code, timeout=120, check=check).stdout

    def logs(self, container: str) -> str:
        done = self.run(*self.cli, "logs", container, check=False)
        return done.stdout + done.stderr


def wait_until(predicate, timeout: float, what: str, interval: float = 3.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)  # polling containers from outside: there is no event to wait on
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def bring_up(engine: Engine, profile: str, services: tuple[str, ...]) -> dict[str, list[str]]:
    """Secrets first, then the profile with two actors; each service's containers, once all are healthy. No
    --requires links: podman's restart policy cannot restart a container whose required container (the
    one-shot secrets) has exited."""
    engine.up("secrets", profile=profile)
    secrets = wait_until(lambda: engine.containers("secrets"), 120, "the secrets container")[0]
    engine.run(*engine.cli, "wait", secrets, timeout=300)
    engine.up("--no-deps", "--scale", "actor=2", profile=profile)
    containers = {s: wait_until(lambda s=s: engine.containers(s), 120, f"{s} containers") for s in services}
    assert len(containers["actor"]) == 2
    for names in containers.values():
        for name in names:
            wait_until(lambda n=name: engine.healthy(n), 300, f"{name} healthy")
    return containers


METRIC = ("import urllib.request; t = urllib.request.urlopen('http://127.0.0.1:9100/metrics', timeout=10).read()"
          ".decode(); print(next((l.split()[1] for l in t.splitlines() if l.startswith('{name} ')), 'nan'))")


def metric(engine: Engine, container: str, name: str) -> float:
    try:
        return float(engine.python(container, METRIC.format(name=name)))
    except AssertionError:  # the service is between a stop and a start
        return float("nan")


def learner_updates(engine: Engine, learner: str) -> float:
    return metric(engine, learner, "optima_learner_policy_version")


@pytest.fixture(scope="module")
def engine():
    engine = Engine()
    wheelhouse = ROOT / "deploy" / "wheelhouse"
    if not list(wheelhouse.glob("torch-*.whl")):
        subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "-d", str(wheelhouse),
                        "torch==2.13.0+cpu"], check=True, timeout=600)
    storage = engine.storage()
    free = shutil.disk_usage(storage).free
    if free < BUILD_DISK_BYTES:
        pytest.fail(f"the image build needs about {BUILD_DISK_BYTES / 2**30:.0f} GiB free where the engine keeps "
                    f"images ({storage}) and has {free / 2**30:.1f} GiB", pytrace=False)
    started = time.monotonic()
    sources = subprocess.run([str(ROOT / "tools" / "sources_digest.sh")], capture_output=True, text=True,
                             check=True).stdout.strip()
    engine.run(*engine.cli, "build", "--build-arg", f"SOURCES={sources}", "-t", IMAGE, ".", timeout=1800)
    engine.build_s = time.monotonic() - started
    yield engine
    for profile in ("local", "split"):
        engine.down(profile)
    for leftover in engine.run(*engine.cli, "ps", "-aq", "--filter", f"label=com.docker.compose.project={PROJECT}",
                               check=False).stdout.split():
        engine.run(*engine.cli, "rm", "-f", leftover, check=False)
    for volume in ("runs", "secrets"):
        engine.run(*engine.cli, "volume", "rm", "-f", f"{PROJECT}_{volume}", check=False)


@pytest.mark.timeout(2400)
def test_compose_local_profile_trains_survives_an_actor_and_resumes_the_learner(engine):
    report = {"image_build_s": round(engine.build_s, 1)}
    image = engine.run(*engine.cli, "image", "inspect", IMAGE, "--format", "{{.Size}}").stdout
    report["image_bytes"] = int(image.strip())
    for command in (["router", "--help"], ["actor", "--help"], ["inference", "--help"], ["buffer", "--help"],
                    ["learner", "--help"]):
        engine.run(*engine.cli, "run", "--rm", IMAGE, *command, timeout=120)
    trained = engine.run(*engine.cli, "run", "--rm", "--entrypoint", "optima", IMAGE, "train", "--budget", "20s",
                         "--set", "scenario.num_vehicles=8", "--set", "actor.num_envs=2", "--set",
                         "buffer.batch_sequences=16", "--set", "run.eval_episodes=2", "--set", "run.eval_envs=2",
                         timeout=600)
    assert "success_rate" in trained.stdout, trained.stdout[-2000:]

    started = time.monotonic()
    services = ("router", "local-buffer", "local-learner", "local-inference", "actor", "tensorboard")
    containers = bring_up(engine, "local", services)
    report["healthy_after_s"] = round(time.monotonic() - started, 1)
    learner = containers["local-learner"][0]

    first = wait_until(lambda: (v := learner_updates(engine, learner)) >= 3 and v, 300, "3 learner updates")
    window_start = time.monotonic()
    checkpoints = lambda: engine.python(learner, "import pathlib; print(*sorted(p.name for p in pathlib.Path("
                                                 "'/data/runs/intersection-40/checkpoints').glob('update-*')))")
    wait_until(lambda: checkpoints().split(), 300, "a checkpoint in the runs volume")
    wait_until(lambda: time.monotonic() - window_start >= 60, 90, "a 60-second throughput window")
    now = learner_updates(engine, learner)
    report["samples_per_s"] = round((now - first) * BATCH_AGENT_STEPS / (time.monotonic() - window_start), 1)
    report["window_s"] = round(time.monotonic() - window_start, 1)
    assert now > first

    # an actor container killed from outside stays down (a manual kill); training goes on with the other
    gone, crashing = containers["actor"]
    engine.run(*engine.cli, "kill", gone)
    before = learner_updates(engine, learner)
    wait_until(lambda: learner_updates(engine, learner) >= before + 3, 300, "updates with one actor killed")
    # an actor whose process dies is restarted by the restart policy. The exec takes its own container down, so
    # the engine may not report the exec's exit ("exec died event ... not found" from podman under load): the
    # restart below is what is checked
    engine.python(crashing, "import os, signal\nfor p in os.listdir('/proc'):\n if p.isdigit() and int(p) not in "
                            "(1, os.getpid()) and b'serve' in open(f'/proc/{p}/cmdline', 'rb').read(): "
                            "os.kill(int(p), signal.SIGKILL)", check=False)
    wait_until(lambda: engine.state(crashing)[1] >= 1 and engine.state(crashing)[0] == "running", 120,
               f"{crashing} restarted by its restart policy")
    wait_until(lambda: engine.healthy(crashing), 300, f"{crashing} healthy again")

    # the learner stops cleanly (final checkpoint), starts again, and resumes past its version
    engine.run(*engine.cli, "stop", "-t", "60", learner, timeout=120)
    stopped_at = engine.run(*engine.cli, "run", "--rm", "-v", f"{PROJECT}_runs:/data/runs:ro", "--entrypoint",
                            "python", IMAGE, "-c", "import json; print(json.load(open('/data/runs/intersection-40/"
                            "checkpoints/published.json'))['version'])").stdout
    stopped_at = int(stopped_at.strip())
    engine.run(*engine.cli, "start", learner)
    wait_until(lambda: engine.healthy(learner), 300, "the restarted learner healthy")
    wait_until(lambda: learner_updates(engine, learner) >= stopped_at + 2, 300, "updates after the restart")
    assert "resumed from" in engine.logs(learner)
    report["total_s"] = round(time.monotonic() - started, 1)
    REPORT.parent.mkdir(exist_ok=True)
    REPORT.write_text(json.dumps(report, indent=2))
    print(json.dumps(report))


@pytest.mark.timeout(1200)
def test_compose_split_profile_trains_on_two_learner_ranks_and_two_inference_replicas(engine):
    """The paper's split: both learner ranks step together (the version advances on each), both inference
    replicas answer actors' requests; its samples/s go to the report beside the local profile's."""
    engine.down("local")
    started = time.monotonic()
    services = ("router", "buffer", "learner-0", "learner-1", "inference-0", "inference-1", "actor")
    containers = bring_up(engine, "split", services)
    learners = containers["learner-0"] + containers["learner-1"]
    replicas = containers["inference-0"] + containers["inference-1"]
    first = wait_until(lambda: min(learner_updates(engine, n) for n in learners) >= 3 and
                       [learner_updates(engine, n) for n in learners], 420, "3 updates on both learner ranks")
    answered = [metric(engine, r, "optima_inference_requests_total") for r in replicas]
    window_start = time.monotonic()
    wait_until(lambda: time.monotonic() - window_start >= 45, 60, "a 45-second throughput window")
    now = [learner_updates(engine, n) for n in learners]
    seconds = time.monotonic() - window_start
    assert all(b > a for a, b in zip(first, now)), (first, now)
    more = [metric(engine, r, "optima_inference_requests_total") - a for r, a in zip(replicas, answered)]
    assert all(m > 0 for m in more), f"requests answered per replica in the window: {more}"
    report = json.loads(REPORT.read_text()) if REPORT.is_file() else {}
    report["split"] = {"healthy_after_s": round(window_start - started, 1), "window_s": round(seconds, 1),
                       "samples_per_s": round((min(now) - min(first)) * BATCH_AGENT_STEPS / seconds, 1),
                       "requests_per_replica": more}
    REPORT.parent.mkdir(exist_ok=True)
    REPORT.write_text(json.dumps(report, indent=2))
    print(json.dumps(report["split"]))
