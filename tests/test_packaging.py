"""The package installs and runs from its own metadata: every import is a declared dependency, every source
package is in the wheel (the services as optima.services.*, no generic top-level `services`), and the default
config is package data."""

import ast
import importlib.metadata
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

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
