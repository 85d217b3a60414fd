"""The package installs and runs from its own metadata: every import is a declared dependency, every source
package is in the wheel (the services as optima.services.*, no generic top-level `services`), and the default
config is package data."""

import ast
import dataclasses
import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def source_packages() -> set[str]:
    found = set()
    for top, name in ((ROOT / "optima", "optima"), (ROOT / "services", "optima.services")):
        for folder in [top, *[p for p in top.rglob("*") if p.is_dir() and "__pycache__" not in p.parts]]:
            if any(folder.glob("*.py")) or any(folder.glob("*.yaml")):
                found.add(".".join([name, *folder.relative_to(top).parts]))
    return found


def test_the_declared_package_list_is_the_source_tree():
    assert set(PYPROJECT["tool"]["setuptools"]["packages"]) == source_packages()
    assert PYPROJECT["tool"]["setuptools"]["package-dir"] == {"optima.services": "services"}


def third_party_imports() -> set[str]:
    names = set()
    for path in [*(ROOT / "optima").rglob("*.py"), *(ROOT / "services").rglob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != "optima"}


def test_every_import_is_a_declared_dependency():
    declared = {re.split(r"[<>=!~\[ ;]", d, maxsplit=1)[0].lower().replace("_", "-")
                for d in PYPROJECT["project"]["dependencies"]}
    providers = importlib.metadata.packages_distributions()
    missing = {}
    for name in third_party_imports():
        dists = {d.lower().replace("_", "-") for d in providers.get(name, [])}
        if not dists & declared:
            missing[name] = sorted(dists) or "not installed"
    assert not missing, f"imported but not in pyproject.toml's dependencies: {missing}"


def test_the_wheel_holds_the_services_in_the_namespace_and_the_config(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "-w",
                    str(tmp_path), str(ROOT)], check=True, capture_output=True, timeout=300)
    names = zipfile.ZipFile(next(tmp_path.glob("optima-*.whl"))).namelist()
    assert "optima/configs/local.yaml" in names
    assert "optima/experiments/paper.yaml" in names
    for experiment in (ROOT / "optima" / "experiments" / "catalog").glob("*.yaml"):
        assert f"optima/experiments/catalog/{experiment.name}" in names
    for service in ("actor", "inference", "buffer", "learner"):
        assert f"optima/services/{service}/main.py" in names
    assert not [n for n in names if n.split("/")[0] not in ("optima",) and ".dist-info/" not in n]


LAYERS_ALONE = {
    "simulator": ("optima.sim, optima.sim.adapters, optima.sim.reference, optima.sim.scripted, optima.sim.render",
                  ("optima.algos", "optima.rl", "optima.wire", "optima.services", "optima.app", "optima.v1",
                   "optima.config", "optima.experiments", "torch", "zenoh", "google.protobuf")),
    "wire": ("optima.wire.session, optima.wire.keys, optima.wire.codec, optima.wire.access, optima.wire.tls",
             ("optima.algos", "optima.rl", "optima.sim", "optima.services", "optima.app", "optima.config",
              "optima.experiments", "torch")),
}


@pytest.mark.parametrize("layer", sorted(LAYERS_ALONE))
def test_a_bottom_layer_imports_alone(layer):
    """The simulator (its adapters, reference, scripted policies and renderer) loads no RL, transport, protobuf
    or composed-config module; the wire layer no simulator, RL or composed config. Each owns its config section
    (optima.sim.config, optima.wire.config); optima.config composes and re-exports them."""
    modules, above = LAYERS_ALONE[layer]
    code = f"import sys, {modules}\nprint(' '.join(sorted(sys.modules)))"
    loaded = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True,
                            timeout=120).stdout.split()
    assert not [m for m in loaded if m in above or m.startswith(tuple(f"{a}." for a in above))]


def test_the_layers_contract_holds_and_an_upward_import_breaks_it(tmp_path):
    """pyproject.toml's import-linter contract over the source tree, then over a copy with one upward import
    (the simulator importing the algorithms): that one must be reported broken."""
    lint = [sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command as c; sys.exit(c())"]
    kept = subprocess.run(lint, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert kept.returncode == 0 and "0 broken" in kept.stdout, kept.stdout[-3000:]
    for name in ("optima", "services"):
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    scripted = tmp_path / "optima" / "sim" / "scripted.py"
    scripted.write_text(scripted.read_text() + "\nimport optima.algos  # an upward import\n")
    broken = subprocess.run(lint, cwd=tmp_path, capture_output=True, text=True, timeout=300,
                            env={**os.environ, "PYTHONPATH": str(tmp_path)})
    assert broken.returncode != 0 and "optima.sim.scripted -> optima.algos" in broken.stdout, broken.stdout[-3000:]


def test_the_registry_is_the_one_list_of_algorithms():
    """Every algorithm folder is registered and every registered name is a folder declaring itself; outside its
    folder and the registry no source file spells an algorithm's name as a string (the CLI, the config, the
    launcher read the registry), save the config's default algorithm. Adding one is its folder and one line."""
    from optima.algos import ALGORITHMS, REGISTERED
    from optima.config import ALGORITHM_NAMES, OptimaConfig

    algos = ROOT / "optima" / "algos"
    folders = sorted(p.parent.name for p in algos.glob("*/__init__.py"))
    assert folders == sorted(REGISTERED) == sorted(ALGORITHM_NAMES)
    assert all(ALGORITHMS[name].name == name for name in REGISTERED)
    sections = {f.name: f.type for f in dataclasses.fields(OptimaConfig)}
    assert all(sections[name] is ALGORITHMS[name].config for name in REGISTERED)
    allowed = {("optima/config.py", '"ppo"')}  # AlgoConfig.name's default
    spelled = []
    for path in sorted([*(ROOT / "optima").rglob("*.py"), *(ROOT / "services").rglob("*.py")]):
        rel = path.relative_to(ROOT).as_posix()
        if rel == "optima/algos/__init__.py":
            continue
        text = path.read_text()
        for name in REGISTERED:
            if rel.startswith(f"optima/algos/{name}/"):
                continue
            for literal in (f'"{name}"', f"'{name}'"):
                if literal in text and (rel, literal) not in allowed:
                    spelled.append((rel, literal))
    assert not spelled, f"algorithm names spelled outside the registry: {spelled}"
