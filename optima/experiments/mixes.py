"""Several variants' policies in one scene: a declaration's `mixes` (name -> variant -> share of the policy
vehicles), e.g. the baseline policy and the safe-distance + right-of-way one half and half.

Once every variant of a mix has finished a seed, that seed's chosen checkpoints drive the first variant's
scenario together (the groups dealt out at random every episode: the simulator's `policy_groups`) on the
evaluation's own episode seeds, so that each policy alone and in the mix meets the same spawns;
mixes/<mix>-s<seed>.json holds the summary. The table (mix.md, mix.csv) puts each variant alone (its own
evaluation) beside its group in each mix, in per-vehicle units (success and exits as a share of the group's
vehicles, crash vehicle-steps per vehicle) so that a group of 20 compares with a scene of 40, and counts the
contacts between the groups.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from rich.console import Console

from optima.app.evaluate import evaluate, summarize
from optima.experiments.spec import Experiment, mix_counts
from optima.experiments.stats import cell, interval
from optima.files import write_atomic
from optima.policies import load_policy

COLUMNS = (("success %", "success_rate", 100.0), ("crash vehicle-steps / vehicle", "crash_vehicle", None),
           ("out of road %", "out_of_road", None), ("velocity m/s", "velocity_mean", 1.0),
           ("acceleration m/s²", "acceleration", 1.0))
"""(heading, metric, scale): scale None divides by the group's vehicles (and out of road then gives 100x)"""


def evaluate_mixes(experiment: Experiment, jobs: list, out: Path, eval_episodes: int, eval_seed: int,
                   console: Console) -> None:
    """Each mix x seed whose variants have all finished and that has no result yet: evaluate it, write it."""
    results = {(j.variant, j.seed): j for j in jobs if j.result_path.is_file()}
    for name, shares in experiment.mixes.items():
        for seed in sorted({j.seed for j in jobs}):
            path = out / "mixes" / f"{name}-s{seed}.json"
            if path.is_file() or not all((v, seed) in results for v in shares):
                continue
            members = [results[(v, seed)] for v in shares]
            scenario = members[0].config.scenario
            groups = mix_counts(shares, scenario.num_vehicles - scenario.human_count, f"mixes {name!r}")
            policies = []
            for job in members:
                chosen = json.loads(job.result_path.read_text())["checkpoint"]
                policies.append(load_policy(job.run_dir / "checkpoints" / chosen)[0])
            console.print(f"  mix {name}, seed {seed}: " + ", ".join(f"{v} x {n}" for v, n in groups))
            episodes = evaluate(policies, scenario, eval_episodes, num_envs=members[0].config.run.eval_envs,
                                seed=members[0].config.run.seed + eval_seed, progress=False, groups=groups)
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, json.dumps({"mix": name, "seed": seed, "groups": [list(g) for g in groups],
                                           "summary": summarize(episodes)}, indent=2))


def collect(out: Path) -> list[dict]:
    """Every finished mix x seed of this folder, for results.json."""
    return [json.loads(p.read_text()) for p in sorted((out / "mixes").glob("*-s*.json"))]


def _value(summary: dict, metric: str, prefix: str, vehicles: int, scale: float | None) -> float | None:
    entry = summary.get(f"{prefix}{metric}")
    if entry is None:
        return None
    return entry["mean"] * (100.0 / vehicles if metric == "out_of_road" else 1.0 / vehicles) if scale is None \
        else entry["mean"] * scale


def table(results: dict) -> tuple[list[dict], list[dict]]:
    """(rows, contacts): per variant alone and per group of each mix, each column's interval over seeds; the
    contacting pairs between and within the groups of each mix."""
    declared = results["experiment"].get("mixes") or {}
    mixes = [m for m in results.get("mixes", []) if m["mix"] in declared]
    # a policy alone drives every policy vehicle of the scene, which a mix's groups share out
    agents = sum(n for _, n in mixes[0]["groups"]) if mixes else results["scenario"]["num_vehicles"][0]
    rows, contacts = [], []
    for variant in dict.fromkeys(v for shares in declared.values() for v in shares):
        alone = [r["summary"] for r in results["runs"] if r["variant"] == variant]
        rows.append(_row("alone", variant, agents, alone, ""))
    for name in declared:
        done = [m for m in mixes if m["mix"] == name]
        if not done:
            continue
        humans = any(m["summary"].get("human_velocity_mean", {}).get("episodes", 0) for m in done)
        names = [variant for variant, _ in done[0]["groups"]] + (["human"] if humans else [])
        for variant, count in done[0]["groups"]:
            rows.append(_row(name, variant, count, [m["summary"] for m in done], f"{variant}_"))
        for a in range(len(names)):
            for b in range(a, len(names)):
                key = f"crash_pairs_{names[a]}_{names[b]}"
                values = [m["summary"][key]["mean"] for m in done if key in m["summary"]]
                if values:
                    contacts.append({"mix": name, "pair": f"{names[a]} – {names[b]}", "seeds": len(values),
                                     "value": interval(values)})
    return rows, contacts


def _row(scene: str, variant: str, vehicles: int, summaries: list[dict], prefix: str) -> dict:
    row = {"scene": scene, "policy": variant, "vehicles": vehicles, "seeds": len(summaries)}
    for heading, metric, scale in COLUMNS:
        values = [_value(s, metric, prefix, vehicles, scale) for s in summaries]
        if values and None not in values:
            row[heading] = interval(values)
    return row


def write(results: dict, out: Path) -> list[Path]:
    """mix.md and mix.csv (nothing when the declaration has no mixes)."""
    if not results["experiment"].get("mixes"):
        return []
    rows, contacts = table(results)
    headings = [h for h, _, _ in COLUMNS]
    lines = [f"# {results['experiment']['name']}: policies alone and mixed in one scene", "",
             "Each variant's chosen policy alone (its own evaluation) and its group in each mix (the same "
             "episode seeds), per vehicle of the group; mean over seeds [95 % bootstrap interval].", "",
             "| scene | policy | vehicles | seeds | " + " | ".join(headings) + " |",
             "|---|---|---:|---:|" + "---:|" * len(headings)]
    lines += [f"| {r['scene']} | {r['policy']} | {r['vehicles']} | {r['seeds']} | "
              + " | ".join(cell(r[h]) if h in r else "–" for h in headings) + " |" for r in rows]
    if contacts:
        lines += ["", "Contacting pairs per episode (vehicle pairs in contact, summed over steps), by the groups "
                      "they join:", "", "| mix | groups | seeds | pair-steps |", "|---|---|---:|---:|"]
        lines += [f"| {c['mix']} | {c['pair']} | {c['seeds']} | {cell(c['value'])} |" for c in contacts]
    (out / "mix.md").write_text("\n".join(lines) + "\n")
    with open(out / "mix.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["scene", "policy", "vehicles", "seeds"] + [f"{h}_{p}" for h in headings
                                                                    for p in ("mean", "low", "high")])
        for r in rows:
            writer.writerow([r["scene"], r["policy"], r["vehicles"], r["seeds"]]
                            + [r[h][p] if h in r else "" for h in headings for p in ("mean", "low", "high")])
    return [out / "mix.md", out / "mix.csv"]
