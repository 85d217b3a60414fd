"""The record schema: what an algorithm's actor records per step, declared once.

A `Field` names one array, its dtype, its per-step shape (symbols resolved by `Dims` from the config) and
whether it is per agent ([.., N, *shape]) or per environment ([.., *shape]: the global state, the policy
version). Actor recording, segment encoding and decoding, buffer storage and learner batching are all
derived from an algorithm's `RecordSchema`, so adding a field is one edit. Fields marked `tail` are also
recorded once after the last step of a segment (the bootstrap value for PPO, the next observation for
off-policy algorithms). Numpy only: the actor and buffer use it without torch.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Literal

import numpy as np

from optima.sim import obs as sim_obs
from optima.sim.core import reward_bound
from optima.sim.costs import cost_bound, travel_bound
from optima.wire.codec import WireError, array, tensor

Per = Literal["agent", "env"]


@dataclass(frozen=True)
class Dims:
    """Sizes the schema's symbolic dimensions stand for."""

    N: int  # vehicles per environment
    O: int  # observation size
    K: int  # neighbours per agent
    F: int  # features per neighbour
    G: int  # global-state size
    A: int = 2  # action size
    feature_bound: float = math.inf  # largest |value| of an observation, neighbour or global-state feature
    reward_bound: float = math.inf  # largest |reward| of one vehicle-step
    cost_bound: float = math.inf  # largest |cost| of one vehicle-step
    travel_bound: float = math.inf  # largest travel time of one vehicle-step

    @classmethod
    def of(cls, scenario) -> "Dims":
        return cls(N=scenario.num_vehicles, O=sim_obs.ObservationLayout.of(scenario).size, K=scenario.neighbours,
                   F=len(sim_obs.neighbour_features(scenario)), G=scenario.num_vehicles * len(sim_obs.GLOBAL_FEATURES),
                   feature_bound=sim_obs.feature_bound(scenario), reward_bound=reward_bound(scenario),
                   cost_bound=cost_bound(scenario), travel_bound=travel_bound(scenario))

    def observation_differences(self, other: "Dims", other_name: str) -> list[str]:
        """The policy-input sizes (O, K, F, G) in which `other` differs, as 'F 8 (the <other_name>'s 7)'."""
        return [f"{k} {getattr(self, k)} (the {other_name}'s {getattr(other, k)})" for k in ("O", "K", "F", "G")
                if getattr(self, k) != getattr(other, k)]

    def resolve(self, shape: tuple) -> tuple[int, ...]:
        return tuple(getattr(self, s) if isinstance(s, str) else int(s) for s in shape)


@dataclass(frozen=True)
class Field:
    name: str
    dtype: str  # numpy dtype name
    shape: tuple = ()  # per step (and per agent when per == "agent"); str entries are Dims symbols
    per: Per = "agent"
    tail: bool = False  # also recorded once after the segment's last step
    finite: bool = True  # floats must be finite (NaN/inf is a rejection)
    bound: str = ""  # a Dims attribute: |values| beyond it cannot come from the scenario (a rejection)

    def step_shape(self, dims: Dims) -> tuple[int, ...]:
        own = dims.resolve(self.shape)
        return (dims.N, *own) if self.per == "agent" else own


@dataclass(frozen=True)
class RecordSchema:
    fields: tuple[Field, ...]

    def __post_init__(self) -> None:
        names = [f.name for f in self.fields]
        if len(set(names)) != len(names):
            raise ValueError(f"record schema repeats a field: {names}")

    def __iter__(self):
        return iter(self.fields)

    def of(self, per: Per) -> tuple[Field, ...]:
        return tuple(f for f in self.fields if f.per == per)

    @property
    def tail_fields(self) -> tuple[Field, ...]:
        return tuple(f for f in self.fields if f.tail)

    def extend(self, *fields: Field) -> "RecordSchema":
        return RecordSchema(self.fields + tuple(fields))


# what every algorithm records of the scene, and what inference receives: declared once
OBSERVATION = Field("observation", "float32", ("O",), bound="feature_bound")
NEIGHBOURS = Field("neighbours", "float32", ("K", "F"), bound="feature_bound")
GLOBAL_STATE = Field("global_state", "float32", ("G",), per="env", bound="feature_bound")
REWARD = Field("reward", "float32", bound="reward_bound")
COST = Field("cost", "float32", bound="cost_bound")
TRAVEL = Field("travel", "float32", bound="travel_bound")
ARRIVED = Field("arrived", "bool")  # the agent reached its exit this step


def check_array(field: Field, a: np.ndarray, expected_shape: tuple[int, ...], where: str,
                dims: Dims | None = None) -> np.ndarray:
    """Dtype, exact shape, finiteness and (with `dims`) the declared bound of one received array (raises
    WireError naming the field)."""
    if a.dtype != np.dtype(field.dtype):
        raise WireError("schema", f"{where}.{field.name}: expected {field.dtype}, got {a.dtype}")
    if a.shape != expected_shape:
        raise WireError("schema", f"{where}.{field.name}: expected shape {expected_shape}, got {a.shape}")
    if field.finite and a.dtype.kind == "f" and not np.isfinite(a).all():
        raise WireError("non_finite", f"{where}.{field.name} has NaN or inf values")
    if field.bound and dims is not None and a.size:
        limit = getattr(dims, field.bound)
        largest = float(np.abs(a).max())
        if largest > limit:
            raise WireError("out_of_range", f"{where}.{field.name} has |value| {largest:.3g} > {limit:.3g}, "
                                            "beyond what the scenario can produce")
    return a


def decode_fields(tensors, fields: tuple[Field, ...], shape_of, where: str,
                  dims: Dims | None = None) -> dict[str, np.ndarray]:
    """A protobuf map of named tensors against the declared fields: every field present, nothing else,
    each with its dtype and the shape `shape_of(field)`."""
    names = {f.name for f in fields}
    unexpected = sorted(set(tensors.keys()) - names)
    if unexpected:
        raise WireError("schema", f"{where}: unexpected fields {unexpected}")
    missing = sorted(names - set(tensors.keys()))
    if missing:
        raise WireError("schema", f"{where}: missing fields {missing}")
    return {f.name: check_array(f, array(tensors[f.name], f.name), shape_of(f), where, dims) for f in fields}


def encode_fields(target, arrays: dict[str, np.ndarray]) -> None:
    """Fill a protobuf map<string, Tensor> from named arrays."""
    for name, a in arrays.items():
        target[name].CopyFrom(tensor(a))


def step_values(before, outputs: dict, version: int, after=None) -> dict:
    """Everything a record may name for one step: the StepResult acted on, the policy's outputs (the action
    among them) and version, and the StepResult after the step (none for a segment's tail)."""
    values = {"observation": before.observation, "neighbours": before.neighbours, "mask": before.active,
              "global_state": before.global_state,
              "policy_version": np.full(before.active.shape[0], version, np.int64), **outputs}
    if after is not None:
        values.update(reward=after.reward, cost=after.cost, travel=after.travel,
                      done=after.terminated | after.truncated, terminated=after.terminated,
                      truncated=after.truncated, arrived=after.events["arrived"])
    return values


class SegmentRecorder:
    """Per-step arrays of some of an actor's environments (`envs`, all by default) for one segment, as the
    schema declares; cut per environment.

    `record(values)` takes a dict with at least every schema field's name (the actor's step values, every one
    with the actor's environments first); `segments(tail)` takes the values after the last step for the tail
    fields.
    """

    def __init__(self, schema: RecordSchema, envs: slice = slice(None)):
        self.schema, self.envs = schema, envs
        self.steps: dict[str, list[np.ndarray]] = {f.name: [] for f in schema}

    def __len__(self) -> int:
        return len(next(iter(self.steps.values())))

    def record(self, values: dict[str, np.ndarray]) -> None:
        for f in self.schema:
            self.steps[f.name].append(np.asarray(values[f.name][self.envs], dtype=f.dtype))

    def segments(self, tail_values: dict[str, np.ndarray]):
        """Yield (the actor's env index, steps {name: [H, ...]}, tail {name: [...]}) for each environment."""
        stacked = {k: np.stack(v) for k, v in self.steps.items()}  # [H, E, ...]
        tail = {f.name: np.asarray(tail_values[f.name][self.envs], dtype=f.dtype) for f in self.schema.tail_fields}
        envs = next(iter(stacked.values())).shape[1]
        for e in range(envs):
            yield (self.envs.start or 0) + e, {k: np.ascontiguousarray(v[:, e]) for k, v in stacked.items()}, \
                {k: np.ascontiguousarray(v[e]) for k, v in tail.items()}


def staggered_groups(num_envs: int, horizon: int, groups: int) -> list[tuple[slice, int]]:
    """The actor's environments in `groups` contiguous groups, each with the step it starts recording at,
    spread over one horizon: the groups' segments then end at evenly spaced steps, so an actor's data reaches
    the buffer a fraction of a segment at a time instead of in one lump of num_envs segments."""
    groups = max(1, min(groups, num_envs))
    bounds = np.linspace(0, num_envs, groups + 1).round().astype(int)
    return [(slice(int(a), int(b)), (g * horizon) // groups) for g, (a, b) in enumerate(zip(bounds[:-1], bounds[1:]))]


def carried_steps(mask: np.ndarray) -> np.ndarray:
    """[H, N] bool: the agent-steps a segment carries of its per-agent fields, those an agent acted at and the
    step after each (the next state an off-policy transition reads). No receiver reads any other: GAE, the
    scalers and the stores look at a step only where its mask is set, and at its successor."""
    carried = mask.copy()
    carried[1:] |= mask[:-1]
    return carried


def segment_message(messages_pb2, header, algo: str, env_index: int, steps: dict, tail: dict,
                    schema: RecordSchema):
    """One TrajectorySegment from an environment's recorded steps ([H, ...] each); its per-agent fields
    carry only the `carried_steps` (at 40 vehicles most slots are empty most of the time)."""
    carried = carried_steps(np.asarray(steps["mask"], bool))
    msg = messages_pb2.TrajectorySegment(header=header, env_index=env_index, algo=algo, carried=tensor(carried))
    encode_fields(msg.agent, {f.name: steps[f.name][carried] for f in schema.of("agent")})
    encode_fields(msg.env, {f.name: steps[f.name] for f in schema.of("env")})
    encode_fields(msg.tail, tail)
    return msg


def parse_segment(msg, schema: RecordSchema, dims: Dims, horizon: int, algo: str):
    """(agent [H, N, ...], env, tail) arrays of a decoded TrajectorySegment, every field checked against the
    schema; the agent fields' carried steps put back in place, zeros elsewhere."""
    if msg.algo != algo:
        raise WireError("wrong_algo", f"segment of algorithm {msg.algo!r}, this run trains {algo!r}")
    carried = check_array(Field("carried", "bool"), array(msg.carried, "segment.carried"), (horizon, dims.N),
                          "segment")
    count = int(carried.sum())
    sparse = decode_fields(msg.agent, schema.of("agent"), lambda f: (count, *dims.resolve(f.shape)),
                           "segment.agent", dims)
    agent = {}
    for f in schema.of("agent"):
        agent[f.name] = np.zeros((horizon, *f.step_shape(dims)), f.dtype)
        agent[f.name][carried] = sparse[f.name]
    env = decode_fields(msg.env, schema.of("env"), lambda f: (horizon, *f.step_shape(dims)), "segment.env", dims)
    tail = decode_fields(msg.tail, schema.tail_fields, lambda f: f.step_shape(dims), "segment.tail", dims)
    if "policy_version" in env and (env["policy_version"] < 0).any():
        raise WireError("schema", "segment.env.policy_version has negative versions")
    return agent, env, tail


@dataclass(frozen=True)
class Measured:
    """What the buffer measured on recent training episodes, the same for every learner rank: what a
    constrained update moves its multipliers on. A TrainingBatch carries each as episode_<name>; NaN: nothing
    measured yet (an off-policy store measures nothing)."""

    cost: float = math.nan
    """safety cost per scene-episode (ppo.cost_limit's unit)"""
    success: float = math.nan
    """the fraction of vehicle-episodes that arrived (what ppo.constraint_start_success waits for)"""
    travel: float = math.nan
    """travel time per vehicle-episode in steps: to its arrival, the horizon for one that did not arrive
    (ppo.travel_limit's unit)"""

    @classmethod
    def of_batch(cls, msg) -> "Measured":
        return cls(**{f.name: float(getattr(msg, f"episode_{f.name}")) for f in fields(cls)})

    @classmethod
    def largest(cls, dims: Dims, horizon: int) -> "Measured":
        """The largest value each measure can take in this scenario."""
        return cls(cost=dims.N * horizon * dims.cost_bound, success=1.0, travel=float(horizon))

    def checked(self, dims: Dims, horizon: int) -> "Measured":
        """Itself, each measure NaN or within [0, what the scenario can produce] (else a WireError naming it)."""
        for name, largest in asdict(Measured.largest(dims, horizon)).items():
            value = getattr(self, name)
            if not (math.isnan(value) or 0.0 <= value <= largest):
                raise WireError("out_of_range", f"batch.episode_{name} {value:.3g} is outside [0, {largest:.3g}]")
        return self


def batch_message(messages_pb2, header, algo: str, agent: dict, env: dict, info: dict):
    measured = {f"episode_{k}": float(v) for k, v in asdict(info.get("measured", Measured())).items()}
    msg = messages_pb2.TrainingBatch(header=header, algo=algo, learner_version=int(info["learner_version"]),
                                     mean_version_gap=float(info["mean_version_gap"]), **measured)
    encode_fields(msg.agent, agent)
    encode_fields(msg.env, env)
    return msg


def parse_batch(msg, schema: RecordSchema, dims: Dims, algo: str) -> tuple[dict, dict]:
    """(agent rows, env rows) of a decoded TrainingBatch; row indices must point at rows that exist."""
    if msg.algo != algo:
        raise WireError("wrong_algo", f"batch of algorithm {msg.algo!r}, this learner trains {algo!r}")
    if "env_row" not in msg.agent or "global_state" not in msg.env:
        raise WireError("schema", "batch without env_row or global_state")
    rows_m = tuple(msg.agent["env_row"].shape)[:1]
    rows_r = tuple(msg.env["global_state"].shape)[:1]
    if len(rows_m) != 1 or len(rows_r) != 1:
        raise WireError("schema", "batch row counts missing")
    m, r = rows_m[0], rows_r[0]
    agent = decode_fields(msg.agent, schema.of("agent"), lambda f: (m, *dims.resolve(f.shape)), "batch.agent", dims)
    env = decode_fields(msg.env, schema.of("env"), lambda f: (r, *dims.resolve(f.shape)), "batch.env", dims)
    for name in ("env_row", "next_env_row"):
        if name in agent and agent[name].size and not (0 <= agent[name].min() and agent[name].max() < r):
            raise WireError("schema", f"batch.agent.{name} points outside the {r} environment rows")
    return agent, env
