"""The deployment files, statically: the compose file validates against the Compose specification and its
profiles hold what they promise; every kustomize overlay renders and every object validates against the
Kubernetes schema; and both mount the very config the local launcher uses, with placement layered over it.
(tests/compose runs the containers for real.)"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml

from optima.cli import build_parser
from optima.config import load_config

ROOT = Path(__file__).resolve().parents[1]
LOCAL = ROOT / "optima" / "configs" / "local.yaml"
COMPOSE = yaml.safe_load((ROOT / "deploy" / "compose.yaml").read_text())
K8S_VERSION = "1.32"


def compose_errors(document) -> list[str]:
    # the Compose specification's JSON schema as docker-compose 1.29.2 ships it (tests/data/compose_spec.json)
    schema = json.loads((ROOT / "tests" / "data" / "compose_spec.json").read_text())
    return [f"{list(e.path)}: {e.message}" for e in jsonschema.Draft7Validator(schema).iter_errors(document)]


def test_the_compose_file_validates_and_a_wrong_one_does_not():
    assert compose_errors(COMPOSE) == []
    broken = json.loads(json.dumps(COMPOSE))
    broken["services"]["router"]["healthcheck"]["intervall"] = "5s"
    assert compose_errors(broken)


def services_of(profile: str) -> dict:
    return {name: s for name, s in COMPOSE["services"].items() if not s.get("profiles") or profile in s["profiles"]}


def serve_command(service: dict) -> list[str] | None:
    entry = service.get("entrypoint")
    return None if entry else ["serve", *service["command"]]


@pytest.mark.parametrize("profile, learners, inference", [("local", 1, 1), ("split", 2, 2), ("gpu", 2, 2)])
def test_each_profile_runs_what_it_promises(profile, learners, inference):
    services = services_of(profile)
    commands = {name: serve_command(s) for name, s in services.items()}
    kinds = [c[1] for c in commands.values() if c]
    assert kinds.count("learner") == learners and kinds.count("inference") == inference
    assert kinds.count("buffer") == 1 and kinds.count("router") == 1 and kinds.count("actor") == 1
    for name, service in services.items():
        assert service.get("init") is True, name
        assert service["deploy"]["resources"].get("limits") or profile == "gpu", name
        if name != "secrets":
            assert service.get("healthcheck", {}).get("test"), name
            assert service.get("restart") == "unless-stopped", name
        command = commands[name]
        if command is None:
            continue
        args = build_parser().parse_args(command)  # every command is one the CLI accepts
        config = load_config([str(ROOT / "deploy" / v.split(":")[0]) for v in service["volumes"][:2]],
                             args.set)
        if command[1] in ("buffer", "learner"):
            assert config.learner.instances == learners, name  # buffer and ranks agree on the world size
        assert config.transport.router.startswith("tls/") and config.transport.credentials == "/secrets"
        assert "runs:/data/runs" in service["volumes"], name
    if profile == "gpu":
        for name, service in services.items():
            if commands[name] and commands[name][1] in ("learner", "inference"):
                assert service["deploy"]["resources"]["reservations"]["devices"][0]["capabilities"] == ["gpu"]


def test_compose_mounts_the_launchers_own_config_read_only():
    for name, service in COMPOSE["services"].items():
        if serve_command(service):
            source, target, mode = service["volumes"][0].split(":")
            assert (ROOT / "deploy" / source).resolve() == LOCAL and mode == "ro", name


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    if shutil.which("kubectl") is None:
        pytest.skip("KUBECTL MISSING: the Kubernetes manifests were not rendered (install kubectl)")
    tree = tmp_path_factory.mktemp("deploy") / "k8s"
    shutil.copytree(ROOT / "deploy" / "k8s", tree, ignore=shutil.ignore_patterns("secrets"))
    subprocess.run([sys.executable, "-m", "optima.cli", "secrets", "--out", str(tree / "base" / "secrets"),
                    "--tls-host", "router", "--tls-host", "router.optima.svc"], check=True, capture_output=True)
    out = {}
    for overlay in ("local", "gpu"):
        done = subprocess.run(["kubectl", "kustomize", str(tree / "overlays" / overlay)], capture_output=True,
                              text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        out[overlay] = [d for d in yaml.safe_load_all(done.stdout) if d]
    return out


def test_every_rendered_object_validates_against_the_kubernetes_schema(rendered):
    import kubernetes_validate

    for overlay, objects in rendered.items():
        for obj in objects:
            kubernetes_validate.validate(obj, K8S_VERSION, strict=True)
    broken = json.loads(json.dumps(next(o for o in rendered["local"] if o["kind"] == "StatefulSet")))
    broken["spec"]["replicas"] = "two"
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(broken, K8S_VERSION, strict=True)


def by_kind(objects, kind: str) -> dict:
    return {o["metadata"]["name"]: o for o in objects if o["kind"] == kind}


@pytest.mark.parametrize("overlay, ranks, replicas", [("local", 1, 1), ("gpu", 2, 2)])
def test_the_overlays_place_the_services(rendered, overlay, ranks, replicas, tmp_path):
    objects = rendered[overlay]
    configmap = next(iter(by_kind(objects, "ConfigMap").values()))
    assert configmap["data"]["optima.yaml"] == LOCAL.read_text()  # the launcher's own config, unchanged
    files = []
    for key in ("optima.yaml", "placement.yaml"):  # layered as the pods read them
        files.append(tmp_path / f"{overlay}-{key}")
        files[-1].write_text(configmap["data"][key])
    config = load_config([str(f) for f in files])
    assert config.learner.instances == ranks and config.inference.replicas == replicas
    learner = by_kind(objects, "StatefulSet")["learner"]
    assert learner["spec"]["replicas"] == ranks
    assert by_kind(objects, "Deployment")["inference"]["spec"]["replicas"] == replicas
    headless = by_kind(objects, "Service")["learner"]["spec"]
    assert headless["clusterIP"] == "None" and headless["publishNotReadyAddresses"] is True
    assert config.learner.dist_host == f"learner-0.{learner['spec']['serviceName']}"
    workloads = [*by_kind(objects, "Deployment").values(), learner]
    for workload in workloads:
        pod = workload["spec"]["template"]
        assert pod["metadata"]["annotations"]["prometheus.io/scrape"] == "true"
        assert pod["metadata"]["labels"]["app.kubernetes.io/part-of"] == "optima"
        for container in pod["spec"]["containers"]:
            assert container["readinessProbe"]["httpGet"]["path"] == "/readyz"
            assert container["livenessProbe"]["httpGet"]["path"] == "/livez"
            assert container["resources"]["requests"] and container["resources"]["limits"]
            build_parser().parse_args(["serve", *[a.replace("$(RANK)", "0") for a in container["args"]]])
    assert "router" in by_kind(objects, "NetworkPolicy") and "learner" in by_kind(objects, "PodDisruptionBudget")
    assert "actor" in by_kind(objects, "HorizontalPodAutoscaler")
    gpus = sum(w["spec"]["replicas"] * c["resources"]["limits"].get("nvidia.com/gpu", 0) for w in workloads
               for c in w["spec"]["template"]["spec"]["containers"])
    assert gpus == (ranks + replicas if overlay == "gpu" else 0)  # the paper's 2 inference + 2 training GPUs
    if overlay == "gpu":
        assert config.inference.device == "cuda" and config.learner.device == "cuda"


def test_the_manifests_config_is_the_launchers():
    assert (ROOT / "deploy" / "k8s" / "base" / "optima.yaml").read_text() == LOCAL.read_text()


def test_the_image_is_one_stage_with_mounted_inputs_non_root_and_serves():
    text = (ROOT / "Dockerfile").read_text()
    assert "ARG BASE=python:3.11-slim" in text and text.count("\nFROM ") == 1
    # the wheels and sources reach the build by bind mounts, so no layer holds a copy of them
    assert "\nCOPY " not in text and "--mount=type=bind,source=deploy/wheelhouse" in text
    after_user = text.split("\nUSER optima", 1)[1]
    assert 'ENTRYPOINT ["optima", "serve"]' in after_user and "RUN " not in after_user
    ignored = [l for l in (ROOT / ".dockerignore").read_text().splitlines() if l and not l.startswith("#")]
    assert ignored[0] == "*" and not any(p in ignored for p in ("!runs/", "!.venv/", "!tests/"))


def test_the_embedded_config_sets_only_what_differs_from_the_model():
    """One default per key: a key local.yaml sets to its dataclass default is a second spelling of that default
    (the two drift apart); the embedded default is the model's defaults with these deltas."""
    import yaml

    from optima.config import OptimaConfig, to_dict

    defaults, local = to_dict(OptimaConfig()), yaml.safe_load(LOCAL.read_text())
    same = [f"{section}.{key}" for section, keys in local.items() for key, value in keys.items()
            if defaults[section][key] == value]
    assert not same, f"local.yaml repeats the model's defaults: {same}"
