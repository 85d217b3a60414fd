"""Experiments as data: one YAML file each (its variants as config overrides), found, checked and resolved here.

A declaration (optima/experiments/catalog/<name>.yaml, or experiments/<name>.yaml in the working directory,
which takes precedence):

    title: PPO vs SAC vs DDPG            # one line
    paper: II                            # optional: the paper's table these variants reproduce (paper.yaml)
    description: what it compares and what the paper found
    budget: 20m                          # default training budget of each variant x seed
    set: {algo.policy: ctde}             # overrides every variant shares
    variants:                            # column name -> overrides (section.key: value)
      PPO: {algo.name: ppo}
      SAC: {algo.name: sac}
    evaluate_on:                         # optional: each variant's policy evaluated again on these scenes
      half_human: {scenario.human_vehicles: 0.5}
    mixes:                               # optional: several variants' policies in one scene (mixes.py)
      half_and_half: {PPO: 0.5, SAC: 0.5}  # variant -> its share of the policy vehicles
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import yaml

from optima.algos.schema import Dims
from optima.budget import parse_budget
from optima.config import ConfigError, OptimaConfig, load_config

PAPER_FILE = "paper.yaml"
KEYS = {"title", "paper", "description", "budget", "set", "variants", "evaluate_on", "mixes"}
_OVERRIDE_KEY = re.compile(r"^[a-z_]+\.[a-z_0-9]+$")
RUN_KEYS = {"run.name", "run.runs_dir", "run.seed", "run.budget", "run.evaluate"}
"""Keys the experiment runner sets per variant x seed; declarations and --set may not."""


@dataclass(frozen=True)
class Experiment:
    name: str
    title: str
    variants: dict[str, dict]
    """column name -> overrides, in declaration order"""
    shared: dict = field(default_factory=dict)
    """overrides every variant gets before its own"""
    paper: str = ""
    """the paper's table number ("II"), or "" when the paper has none"""
    description: str = ""
    budget: str = "20m"
    source: str = ""
    """the file it was read from"""
    evaluate_on: dict[str, dict] = field(default_factory=dict)
    """setting name -> scenario overrides: each run's chosen policy is evaluated again on each (crosseval.py)"""
    mixes: dict[str, dict[str, float]] = field(default_factory=dict)
    """mix name -> variant -> share of the policy vehicles: the variants' policies of one seed in one scene"""

    def declaration(self) -> dict:
        """What defines its results (compared when a rerun resumes)."""
        return {"name": self.name, "title": self.title, "paper": self.paper, "set": self.shared,
                "variants": self.variants, **({"evaluate_on": self.evaluate_on} if self.evaluate_on else {}),
                **({"mixes": self.mixes} if self.mixes else {})}


def builtin_dir() -> Path:
    return Path(str(resources.files("optima").joinpath("experiments", "catalog")))


def find(name: str, user_dir: Path) -> Experiment:
    """NAME from the user's folder, else the catalog; or a path to a YAML file."""
    path = Path(name)
    if path.suffix in (".yaml", ".yml") and path.is_file():
        return parse(path)
    for folder in (user_dir, builtin_dir()):
        candidate = folder / f"{name}.yaml"
        if candidate.is_file():
            return parse(candidate)
    known = ", ".join(sorted(available(user_dir))) or "none"
    raise ConfigError(f"no experiment {name!r} (known: {known}; or give a path to a .yaml declaration)")


def available(user_dir: Path) -> dict[str, Path]:
    """name -> declaration file; the user's folder shadows the catalog."""
    found = {p.stem: p for p in sorted(builtin_dir().glob("*.yaml"))}
    if user_dir.is_dir():
        found.update({p.stem: p for p in sorted(user_dir.glob("*.yaml"))})
    return found


def read_declaration(path: Path, kind: str, keys: set[str], required: tuple[str, ...]) -> dict:
    """A YAML declaration's mapping with only `keys` and every one of `required`; each problem is one
    ConfigError naming the `kind` ("experiment", "search"), the file and the key."""
    where = str(path)
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise ConfigError(f"{kind} {where}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{kind} {where} is not valid YAML: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{kind} {where} must be a mapping with {', '.join(required[:-1])} and {required[-1]}")
    unknown = sorted(set(data) - keys)
    if unknown:
        raise ConfigError(f"{kind} {where}: unknown key {unknown[0]!r} (expected one of {sorted(keys)})")
    for key in required:
        if key not in data:
            raise ConfigError(f"{kind} {where}: {key!r} is missing")
    return data


def parse(path: Path) -> Experiment:
    """Read and check a declaration; every problem is one ConfigError naming the file and the key."""
    where = str(path)
    data = read_declaration(path, "experiment", KEYS, ("title", "variants"))
    variants = data["variants"]
    if not isinstance(variants, dict) or not variants:
        raise ConfigError(f"experiment {where}: variants must be a non-empty mapping of name -> overrides")
    budget = str(data.get("budget", "20m"))
    try:
        parse_budget(budget)
    except ConfigError as exc:
        raise ConfigError(f"experiment {where}: budget: {exc}") from None
    experiment = Experiment(
        name=Path(path).stem, title=str(data["title"]), paper=str(data.get("paper") or ""),
        description=" ".join(str(data.get("description", "")).split()), budget=budget, source=where,
        shared=check_overrides(data.get("set") or {}, f"experiment {where}: set"),
        variants={str(name): check_overrides(over or {}, f"experiment {where}: variant {name!r}")
                  for name, over in variants.items()},
        evaluate_on=_settings(data.get("evaluate_on") or {}, where),
        mixes=_mixes(data.get("mixes") or {}, list(variants), where))
    folders = [slug(v) for v in experiment.variants]
    if len(set(folders)) < len(folders):
        raise ConfigError(f"experiment {where}: two variant names give the same folder name {folders}; rename one")
    configs = {}
    for variant in experiment.variants:  # every variant resolves to a valid config, or the file is refused
        config = configs[variant] = resolve(experiment, variant, seed=0, budget=budget, runs_dir="runs")
        for name in experiment.evaluate_on:
            evaluation_scenario(config, experiment.evaluate_on[name], f"experiment {where}: evaluate_on {name!r}")
    for name, shares in experiment.mixes.items():
        first = configs[next(iter(shares))].scenario
        for variant in shares:
            differ = Dims.of(configs[variant].scenario).observation_differences(Dims.of(first), "mix's scene")
            if differ:
                raise ConfigError(f"experiment {where}: mixes {name!r}: variant {variant!r} observes another "
                                  f"scene ({', '.join(differ)}); a mix needs policies that read the same input")
        mix_counts(shares, first.num_vehicles - first.human_count, f"experiment {where}: mixes {name!r}")
    return experiment


def _mixes(data, variants: list[str], where: str) -> dict[str, dict[str, float]]:
    if not isinstance(data, dict):
        raise ConfigError(f"experiment {where}: mixes must be a mapping of name -> {{variant: share}}")
    out = {}
    for name, shares in data.items():
        at = f"experiment {where}: mixes {name!r}"
        if not isinstance(shares, dict) or len(shares) < 2:
            raise ConfigError(f"{at}: give two variants or more, each with its share of the policy vehicles")
        for variant, share in shares.items():
            if variant not in variants:
                raise ConfigError(f"{at}: {variant!r} is not a variant (the variants: {variants})")
            if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0 < share < 1:
                raise ConfigError(f"{at}: {variant!r}: a share is a number between 0 and 1, got {share!r}")
        if abs(sum(shares.values()) - 1.0) > 1e-6:
            raise ConfigError(f"{at}: the shares add up to {sum(shares.values()):g}, not 1")
        out[str(name)] = {str(v): float(x) for v, x in shares.items()}
    return out


def mix_counts(shares: dict[str, float], agents: int, where: str = "mix") -> tuple[tuple[str, int], ...]:
    """(variant, vehicles) per group: each share of the scene's policy vehicles, rounded, the last taking what
    is left; every group needs one vehicle at least."""
    counts = [round(share * agents) for share in list(shares.values())[:-1]]
    counts.append(agents - sum(counts))
    if min(counts) < 1:
        raise ConfigError(f"{where}: {agents} policy vehicles give a group none ({dict(zip(shares, counts))})")
    return tuple(zip(shares, counts))


def _settings(data, where: str) -> dict[str, dict]:
    if not isinstance(data, dict):
        raise ConfigError(f"experiment {where}: evaluate_on must be a mapping of name -> scenario overrides")
    out = {}
    for name, over in data.items():
        over = check_overrides(over or {}, f"experiment {where}: evaluate_on {name!r}")
        if any(not key.startswith("scenario.") for key in over):
            raise ConfigError(f"experiment {where}: evaluate_on {name!r}: only scenario.* keys (the policy is the "
                              f"trained one), got {sorted(over)}")
        out[str(name)] = over
    return out


def evaluation_scenario(config: OptimaConfig, overrides: dict, where: str = "evaluate_on"):
    """The scenario a trained policy is evaluated on again: its own with these overrides, observed alike."""
    try:
        scenario = config.scenario.replace(**{k.partition(".")[2]: v for k, v in overrides.items()})
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    differ = Dims.of(scenario).observation_differences(Dims.of(config.scenario), "trained policy")
    if differ:
        raise ConfigError(f"{where}: changes what the policy observes (its input sizes: {', '.join(differ)}); "
                          "evaluate on scenes it can read")
    return scenario


def check_overrides(data, where: str) -> dict:
    """`data` as overrides a declaration may set: section.key names, none of the runner's own RUN_KEYS."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a mapping of section.key: value")
    for key in data:
        if not isinstance(key, str) or not _OVERRIDE_KEY.match(key):
            raise ConfigError(f"{where}: {key!r} is not a section.key override")
        if key in RUN_KEYS:
            raise ConfigError(f"{where}: {key} is set by the experiment runner per variant and seed")
    return dict(data)


def as_strings(overrides: dict) -> list[str]:
    """Typed overrides as the `section.key=value` strings load_config takes (JSON is valid YAML)."""
    return [f"{key}={json.dumps(value)}" for key, value in overrides.items()]


def slug(variant: str) -> str:
    """A folder and run name for a variant column: 'safe_distance & right-of-way' -> 'safe_distance-right-of-way'."""
    return re.sub(r"[^A-Za-z0-9_]+", "-", variant).strip("-") or "variant"


def resolve(experiment: Experiment, variant: str, seed: int, budget: str, runs_dir: str,
            base: list[str] | None = None, user_set: tuple[str, ...] = ()) -> OptimaConfig:
    """The config one variant x seed trains with: the base config (the embedded default or `base` files), the
    experiment's shared overrides, the variant's, the user's --set, then the runner's run keys."""
    own = {**experiment.shared, **experiment.variants[variant]}
    for item in user_set:
        key = item.partition("=")[0]
        if key in own:
            raise ConfigError(f"--set {key}: the experiment's variants set this key; write a new experiment "
                              f"(a copy of {experiment.source}) to vary it")
        if key in RUN_KEYS:
            raise ConfigError(f"--set {key} is set by the experiment runner per variant and seed")
    run = [f"run.name={slug(variant)}-s{seed}", f"run.runs_dir={runs_dir}", f"run.seed={seed}",
           f"run.budget={budget}", "run.evaluate=false"]
    try:
        return load_config(base, as_strings(own) + list(user_set) + run)
    except ConfigError as exc:
        raise ConfigError(f"experiment {experiment.name}, variant {variant!r}: {exc}") from None


def paper_table(table: str) -> dict[str, dict[str, float]]:
    """The paper's numbers for one table: column -> metric -> value ({} when the paper has no such table)."""
    if not table:
        return {}
    data = yaml.safe_load(resources.files("optima.experiments").joinpath(PAPER_FILE).read_text())
    columns = data["tables"].get(table, {}).get("columns", {})
    return {str(col): {k: float(v) for k, v in metrics.items()} for col, metrics in columns.items()}
