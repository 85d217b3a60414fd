"""The one config model of OPTIMA.

Every section is a frozen dataclass with a docstring per field (CleanRL style). `from_dict` builds a
section from plain data (YAML, CLI overrides) and rejects unknown keys and wrong types with an error that
names the key, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Literal

from optima.algos.ddpg.config import DDPGConfig
from optima.algos.ppo.config import PPOConfig
from optima.algos.sac.config import SACConfig
from optima.budget import Budget, parse_budget, parse_duration
from optima.configtools import ConfigError, check_types, apply_overrides, from_dict, parse_value, to_dict

CRASH_MODES = ("rigid", "continue", "stop", "remove")
_RUN_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
_DEVICE = re.compile(r"^(auto|cpu|cuda(:\d+)?)$")
_HOST = re.compile(r"^([A-Za-z0-9_.-]+|[0-9a-fA-F:]+)$")
_ENDPOINT = re.compile(r"^(tcp|tls|quic|udp)/(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


def check_device(section: str, device: str) -> None:
    if not _DEVICE.match(device):
        raise ConfigError(f"{section}.device must be auto, cpu, cuda or cuda:N, got {device!r}")


def check_host(key: str, host: str) -> None:
    """A host name or an IPv4/IPv6 address (no scheme, no port)."""
    if not _HOST.match(host):
        raise ConfigError(f"{key} must be a host name or an IP address, got {host!r}")


def check_endpoint(key: str, endpoint: str) -> None:
    """A Zenoh locator `proto/host:port` with a TCP/UDP port (0 only where a free one is picked)."""
    match = _ENDPOINT.match(endpoint)
    if not match or int(match.group(3)) > 65535:
        raise ConfigError(f"{key} must be a Zenoh endpoint like tcp/127.0.0.1:7447 (port 0-65535), got {endpoint!r}")


@dataclass(frozen=True)
class ScenarioConfig:
    """The `intersection-40` scenario: road, vehicles, dynamics, sensing, rewards."""

    num_vehicles: int = 40
    """controlled vehicles per episode, all present at reset"""
    lane_width: float = 3.5
    """lane width [m]"""
    lanes_per_direction: int = 2
    """lanes per travel direction on every arm (left lane: left/straight, right lane: right/straight)"""
    corner_radius: float = 7.0
    """radius of the kerb return at each corner of the intersection box [m]. The right turn runs at this +
    lane_width / 2 (8.75 m, above a passenger-car design vehicle's 7.3 m minimum turning radius), so the kinematic
    bicycle's rear inner corner, which swings about 1.5 m inside its centre's path at the slip angle a tight
    turn needs, clears the kerb; at the earlier 5 m it clips it on every right turn (docs/simulator.md)"""
    approach_length: float = 70.0
    """length of each approach (entry) lane up to the intersection box [m]"""
    exit_length: float = 60.0
    """length of each exit lane after the intersection box [m]"""
    arrival_zone: float = 10.0
    """a vehicle arrives when within this distance of the end of its exit lane [m]"""
    vehicles_per_lane: int = 5
    """spawn slots used per entry lane; num_vehicles must fit in lanes x this"""
    spawn_first_gap: float = 6.0
    """distance from the intersection box to the first spawn slot's centre [m]"""
    spawn_spacing: float = 10.0
    """nominal centre-to-centre spacing of spawn slots on a lane [m]"""
    spawn_jitter: float = 1.0
    """uniform longitudinal jitter of each spawn slot, +-this [m] (spacing - 2 jitter >= 8 m)"""
    initial_speed: tuple[float, float] = (4.0, 8.0)
    """initial speed drawn uniformly from this range [m/s]"""
    vehicle_length: float = 5.0
    """vehicle length [m] (highway-env Vehicle.LENGTH)"""
    vehicle_width: float = 2.0
    """vehicle width [m] (highway-env Vehicle.WIDTH)"""
    max_steering: float = math.pi / 4
    """steering angle at action 1 [rad]"""
    max_acceleration: float = 5.0
    """acceleration at throttle 1 [m/s^2]; negative throttle brakes, then reverses below 0 m/s"""
    max_speed: float = 15.0
    """speed cap [m/s], applied as highway-env's clip_actions does"""
    min_speed: float = -5.0
    """reverse speed cap [m/s] (negative)"""
    policy_frequency: float = 10.0
    """policy decisions per second [Hz]"""
    physics_substeps: int = 2
    """kinematic integration sub-steps per policy step"""
    horizon: int = 1000
    """policy steps before the episode is truncated"""
    crash_mode: Literal["rigid", "continue", "stop", "remove"] = "rigid"
    """rigid: vehicles are rigid bodies that block and push each other (overlaps separated, an inelastic impulse
    exchanged along the contact normal, every physics sub-step) and keep driving after a crash, as in the
    paper's MetaDrive setting; continue: they pass through each other; stop: crashed vehicles halt and stay as
    obstacles, their agent is done; remove: they leave the scene"""
    contact_restitution: float = 0.0
    """rigid contacts: coefficient of restitution along the contact normal (0: perfectly inelastic)"""
    contact_friction: float = 0.3
    """rigid contacts: Coulomb coefficient bounding the tangential impulse by this x the normal one"""
    contact_iterations: int = 8
    """rigid contacts: separation passes per sub-step (chains of pushed vehicles need several)"""
    out_of_road_terminal: bool = False
    """whether leaving the road ends the vehicle's episode (penalty_out_of_road once; it then leaves the scene).
    Off here, as the paper's authors ran it; the embedded training default (configs/local.yaml) turns it on, as
    MetaDrive's multi-agent environments do, because PPO learns far more reliably with it (docs/training.md)"""
    lidar_beams: int = 72
    """lidar beams, evenly spaced, beam 0 straight ahead, counter-clockwise"""
    lidar_range: float = 50.0
    """lidar range [m]; observations are distance / range, 1 = nothing seen"""
    neighbours: int = 6
    """k nearest neighbours reported per agent"""
    neighbour_radius: float = 20.0
    """neighbours are only reported within this distance [m]"""
    route_lookahead: tuple[float, ...] = (5.0, 10.0, 20.0)
    """distances ahead along the route of the route points in the observation [m]"""
    reward_progress: float = 1.0
    """reward per metre of progress along the route"""
    reward_speed: float = 0.1
    """reward x speed / max_speed per step"""
    reward_arrival: float = 10.0
    """reward once on arrival"""
    penalty_crash: float = 10.0
    """crash penalty, per crash_penalty_unit (with right_of_way: per pair, weighted by fault)"""
    crash_penalty_unit: Literal["vehicle_step", "pair"] = "vehicle_step"
    """vehicle_step: penalty_crash once per step in contact, however many others are touched (MetaDrive's
    per-step crash flag, the unit of crash_vehicle); pair: once per other vehicle in contact per step"""
    penalty_out_of_road: float = 10.0
    """penalty per out-of-road step"""
    penalty_action_change: float = 0.0
    """smoothness: this x the squared change of the action ([steering, throttle], each in [-1, 1]) since the
    vehicle's previous step, per step (0: off). A jerky policy brakes and accelerates in turn: the paper's
    policies accelerate at 0.6 m/s^2 on average"""
    cost_out_of_road: float = 1.0
    """safety cost of an out-of-road step, beside 1 per vehicle-step in contact (the crash_vehicle unit): what a
    constrained learner (ppo.constraint) bounds. Leaving the road must cost something there, or it becomes the
    way out of a contact"""
    safe_distance: bool = False
    """enable the safe-distance term over the front lidar beams"""
    safe_distance_beams: int = 10
    """front beams watched by the safe-distance term and front_end_distance (10 beams = 50 degrees)"""
    safe_distance_threshold: float = 5.0
    """safe distance [m]; closer than this costs safe_distance_coef x (threshold - d) / threshold"""
    safe_distance_coef: float = 0.5
    """safe-distance penalty at distance 0"""
    right_of_way: bool = False
    """enable right-of-way responsibility: the at-fault vehicle pays 2x the crash penalty, the other 0"""
    svo: bool = False
    """enable neighbour reward mixing r' = cos(phi) r + sin(phi) mean of neighbours' r"""
    svo_phi: float = 0.15 * math.pi
    """SVO angle phi [rad]"""
    svo_radius: float = 20.0
    """neighbours within this distance take part in SVO mixing [m]"""

    @property
    def dt(self) -> float:
        """physics sub-step [s]"""
        return 1.0 / self.policy_frequency / self.physics_substeps

    @property
    def num_entry_lanes(self) -> int:
        return 4 * self.lanes_per_direction

    def __post_init__(self) -> None:
        check_types(self)
        if self.crash_mode not in CRASH_MODES:
            raise ConfigError(f"scenario.crash_mode must be one of {CRASH_MODES}, got {self.crash_mode!r}")
        positive = ("lane_width", "approach_length", "exit_length", "vehicle_length", "vehicle_width",
                    "max_steering", "max_acceleration", "max_speed", "policy_frequency", "lidar_range",
                    "spawn_spacing", "neighbour_radius")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"scenario.{name} must be > 0, got {getattr(self, name)}")
        for name in ("num_vehicles", "lanes_per_direction", "vehicles_per_lane", "physics_substeps",
                     "horizon", "lidar_beams", "contact_iterations"):
            if getattr(self, name) < 1:
                raise ConfigError(f"scenario.{name} must be >= 1, got {getattr(self, name)}")
        if self.lanes_per_direction != 2:
            raise ConfigError("scenario.lanes_per_direction: only 2 lanes per direction are modelled")
        if not 0.0 <= self.contact_restitution <= 1.0 or self.contact_friction < 0:
            raise ConfigError("scenario: contact_restitution must be in [0, 1] and contact_friction >= 0")
        if self.min_speed > 0:
            raise ConfigError(f"scenario.min_speed must be <= 0, got {self.min_speed}")
        if not 0 <= self.penalty_action_change < math.inf:
            raise ConfigError(f"scenario.penalty_action_change must be >= 0 and finite, got "
                              f"{self.penalty_action_change}")
        if not 0 <= self.cost_out_of_road < math.inf:
            raise ConfigError(f"scenario.cost_out_of_road must be >= 0 and finite, got {self.cost_out_of_road}")
        capacity = self.num_entry_lanes * self.vehicles_per_lane
        if self.num_vehicles > capacity:
            raise ConfigError(
                f"scenario.num_vehicles={self.num_vehicles} exceeds the spawn slots "
                f"({self.num_entry_lanes} entry lanes x vehicles_per_lane={self.vehicles_per_lane} = {capacity})")
        last_slot = self.spawn_first_gap + (self.vehicles_per_lane - 1) * self.spawn_spacing + self.spawn_jitter
        if last_slot + self.vehicle_length / 2 > self.approach_length:
            raise ConfigError(
                f"scenario: {self.vehicles_per_lane} spawn slots need {last_slot + self.vehicle_length / 2:.1f} m "
                f"but approach_length is {self.approach_length} m")
        if self.spawn_spacing - 2 * self.spawn_jitter < self.vehicle_length:
            raise ConfigError("scenario: spawn_spacing - 2 spawn_jitter must exceed vehicle_length (spawn overlap)")
        if self.spawn_first_gap < self.vehicle_length / 2:
            raise ConfigError("scenario.spawn_first_gap must be >= vehicle_length / 2")
        if self.corner_radius < 0 or self.corner_radius + self.lane_width / 2 < self.vehicle_length:
            raise ConfigError("scenario.corner_radius: the right-turn radius (corner_radius + lane_width/2) "
                              "must be >= vehicle_length")
        if not 0 < self.safe_distance_beams <= self.lidar_beams:
            raise ConfigError("scenario.safe_distance_beams must be in [1, lidar_beams]")
        lo, hi = self.initial_speed
        if not (self.min_speed <= lo <= hi <= self.max_speed):
            raise ConfigError(f"scenario.initial_speed {self.initial_speed} must lie within [min_speed, max_speed]")
        if self.arrival_zone <= 0 or self.arrival_zone >= self.exit_length:
            raise ConfigError("scenario.arrival_zone must be in (0, exit_length)")
        if not self.route_lookahead or min(self.route_lookahead) <= 0:
            raise ConfigError("scenario.route_lookahead must be positive distances")

    def replace(self, **overrides: Any) -> "ScenarioConfig":
        return from_dict(ScenarioConfig, {**to_dict(self), **overrides}, section="scenario")


@dataclass(frozen=True)
class TransportConfig:
    """Zenoh session options shared by every service (one place, as in the zenoh-python examples)."""

    router: str = "tcp/127.0.0.1:0"
    """endpoint of the Zenoh router every service connects to (the launcher runs it locally); port 0 asks
    `optima train` to pick a free port (written into the run's config.yaml); any other port is used as given"""
    credentials: str = "generate"
    """Zenoh authentication and access control: 'generate' (optima train makes fresh passwords for this run
    under runs/<name>/credentials/, readable by you only, and writes the folder here in the run's
    config.yaml), a folder holding users.txt and <user>.password files (compose, Kubernetes secrets), or
    open for a transport without authentication (anyone who reaches the router can read and send anything)"""
    listen: tuple[str, ...] = ()
    """endpoints the router listens on (`optima serve router`, the local launcher's router); empty: the
    router endpoint itself. Under compose or Kubernetes e.g. tls/0.0.0.0:7447 while services connect to
    tls/router:7447"""
    tls: str = "off"
    """off, or a folder holding ca.pem (every service verifies the router with it) and, for the router,
    router.pem and router.key (`optima secrets --tls-host NAME` writes one); needs tls/ endpoints"""
    zenoh_config: str = ""
    """a Zenoh JSON5 configuration file every session starts from (shared memory, timeouts, mTLS, ...); the
    settings above are applied on top of it (docs/deployment.md lists which)"""
    mode: Literal["client", "peer"] = "client"
    """Zenoh mode of the services"""
    max_message_bytes: int = 64 * 1024 * 1024
    """largest message a service sends or accepts; larger received ones are dropped and counted"""
    block_wait_before_close_ms: int = 60_000
    """how long a BLOCKed publisher waits for a stalled receiver before Zenoh closes the link"""
    query_timeout_s: float = 10.0
    """timeout of one request (inference, batch, latest weights)"""
    status_interval_s: float = 0.5
    """how often each service publishes its ServiceStatus"""
    router_wait_s: float = 60.0
    """how long a service waits (with backoff, never a busy loop) for a router that is gone before it exits"""
    max_version_jump: int = 1000
    """a policy version more than this past the newest one a receiver has seen is rejected as forged (the learner
    counts up by one per update and a restarted learner continues right after what it published)"""

    @property
    def authenticated(self) -> bool:
        return self.credentials != "open"

    def __post_init__(self) -> None:
        check_types(self)
        if self.max_message_bytes < 1024:
            raise ConfigError("transport.max_message_bytes must be >= 1024")
        check_endpoint("transport.router", self.router)
        for endpoint in self.listen:
            check_endpoint("transport.listen", endpoint)
        uses_tls = [e for e in (self.router, *self.listen) if e.startswith("tls/")]
        if self.tls != "off" and len(uses_tls) != 1 + len(self.listen):
            raise ConfigError(f"transport.tls is set, so transport.router and transport.listen must be tls/ "
                              f"endpoints, got {[self.router, *self.listen]}")
        if self.tls == "off" and uses_tls:
            raise ConfigError(f"transport: {uses_tls[0]} is a TLS endpoint but transport.tls is off (give the "
                              "folder with ca.pem)")
        if not self.tls:
            raise ConfigError("transport.tls must be off or a folder, got an empty value")
        if not self.credentials:
            raise ConfigError("transport.credentials must be generate, open or a folder, got an empty value")
        if self.max_version_jump < 1:
            raise ConfigError(f"transport.max_version_jump must be >= 1, got {self.max_version_jump}")
        for key in ("query_timeout_s", "status_interval_s", "router_wait_s"):
            if getattr(self, key) <= 0:
                raise ConfigError(f"transport.{key} must be > 0, got {getattr(self, key)}")


@dataclass(frozen=True)
class ActorConfig:
    """Actors step environments and send observations to inference, segments to the buffer."""

    instances: int = 1
    """actor processes"""
    num_envs: int = 16
    """environments per actor, stepped as one batch"""
    segment_horizon: int = 128
    """steps per trajectory segment"""
    segment_stagger: int = 1
    """groups of environments whose segments end at evenly spaced steps (each group's first segment starts
    horizon / stagger steps after the previous group's; the steps before it are not recorded, once per actor
    start), so data reaches the buffer 1/stagger of a segment at a time; 1: every segment ends at once. Not the
    default: with 4, two 8-minute 16-vehicle runs peaked near 25 % success and fell to 0, where 1 reaches 80 %
    (docs/training.md, Freshness)"""
    seed: int = 0
    """base seed; actor i of a start seeds with (seed, i, a fresh instance id)"""
    vehicle_curriculum: tuple[int, ...] = ()
    """a curriculum over vehicle count: episodes start with this many vehicles per stage (the nearest spawn
    slots of every lane), then the full scenario.num_vehicles; () trains on the full scenario throughout"""
    curriculum_stage_updates: int = 500
    """policy versions (learner updates) per curriculum stage; the actor reads the version of every action"""

    def __post_init__(self) -> None:
        check_types(self)
        for name in ("instances", "num_envs", "segment_horizon", "segment_stagger", "curriculum_stage_updates"):
            if getattr(self, name) < 1:
                raise ConfigError(f"actor.{name} must be >= 1")
        if any(n < 1 for n in self.vehicle_curriculum) or list(self.vehicle_curriculum) != sorted(
                self.vehicle_curriculum):
            raise ConfigError(f"actor.vehicle_curriculum must be vehicle counts >= 1 in increasing order, got "
                              f"{list(self.vehicle_curriculum)}")

    def vehicles_at(self, policy_version: int, full: int) -> int:
        """Vehicles per episode for data generated by this policy version."""
        stage = policy_version // self.curriculum_stage_updates
        return self.vehicle_curriculum[stage] if stage < len(self.vehicle_curriculum) else full


@dataclass(frozen=True)
class InferenceConfig:
    """Inference replicas batch requests from many actors on a dedicated device."""

    replicas: int = 1
    """inference processes; actors spread requests over them and fail over"""
    max_batch: int = 8
    """most requests answered by one forward pass"""
    max_wait_ms: float = 2.0
    """longest a request waits for others to join its batch, and only while an actor heard from in the last
    second has no request in it"""
    device: str = "auto"
    """auto (CUDA when present, else CPU), cpu, cuda, cuda:N"""
    threads: int = 1
    """torch intra-op threads on CPU"""

    def __post_init__(self) -> None:
        check_types(self)
        if self.replicas < 1 or self.max_batch < 1 or self.max_wait_ms < 0 or self.threads < 1:
            raise ConfigError("inference: replicas, max_batch and threads must be >= 1, max_wait_ms >= 0")
        check_device("inference", self.device)


@dataclass(frozen=True)
class BufferConfig:
    """The central buffer: freshness, normalization, batches for the learners."""

    max_version_gap: float = 8.0
    """agent-sequences whose mean policy-version gap to the learner exceeds this are discarded"""
    batch_sequences: int = 4096
    """agent-sequences (of segment_horizon steps) per training batch, split over the learners"""
    capacity_batches: float = 2.0
    """queue capacity in batches; actors are held back (backpressure) while it is full"""
    normalization: Literal["off", "reward", "advantage", "reward_and_advantage"] = "reward_and_advantage"
    """on-policy: off; reward: divide rewards by the running std of discounted returns (per agent stream);
    advantage: subtract the running mean and divide by the running std of advantages; reward_and_advantage:
    both, the paper's (without reward normalization the critic learns nothing: docs/training.md)"""
    replay_capacity: int = 1_000_000
    """off-policy replay: agent-steps kept; the oldest segments are evicted beyond it"""
    replay_min: int = 20_000
    """off-policy replay: agent-steps collected before the first batch is served"""
    state_every_s: float = 30.0
    """the buffer saves its own state (normalizer statistics, counters) this often, and on stop"""
    cost_window_episodes: int = 16
    """on-policy: the episode cost sent with every batch (what ppo.constraint's multiplier follows) is the mean
    over the most recent this many scene-episodes' worth of finished vehicle-episodes"""

    def __post_init__(self) -> None:
        check_types(self)
        if self.cost_window_episodes < 1:
            raise ConfigError(f"buffer.cost_window_episodes must be >= 1, got {self.cost_window_episodes}")
        if self.max_version_gap < 0 or self.batch_sequences < 1 or self.capacity_batches < 1:
            raise ConfigError("buffer: max_version_gap >= 0, batch_sequences >= 1, capacity_batches >= 1")
        if self.replay_capacity < 1 or not 0 <= self.replay_min <= self.replay_capacity:
            raise ConfigError("buffer: replay_capacity >= 1 and 0 <= replay_min <= replay_capacity")
        if not self.state_every_s > 0:
            raise ConfigError("buffer.state_every_s must be > 0")


ALGORITHMS = ("ppo", "sac", "ddpg")
POLICIES = ("ctde", "ctce")


@dataclass(frozen=True)
class AlgoConfig:
    """Which algorithm trains which kind of policy; each algorithm's own settings are in its section."""

    name: Literal["ppo", "sac", "ddpg"] = "ppo"
    """ppo (on-policy queue, GAE in the buffer), sac or ddpg (replay buffer); see optima/algos/<name>/"""
    policy: Literal["ctde", "ctce"] = "ctde"
    """ctde: each vehicle's actor sees its own observation, the critic also the global state; ctce: the
    actor's per-vehicle hidden vectors are pooled (mean and max) over the vehicles of an environment and given
    back to every vehicle, in training and at execution"""
    hidden: tuple[int, ...] = (256, 256)
    """hidden layer sizes of actor and critic (tanh)"""

    def __post_init__(self) -> None:
        check_types(self)
        if not self.hidden or min(self.hidden) < 1:
            raise ConfigError("algo.hidden needs at least one layer, every size >= 1")
        if self.policy == "ctce" and len(self.hidden) < 2:
            raise ConfigError("algo.hidden: a ctce policy needs two layers or more (encoder, then head)")


@dataclass(frozen=True)
class LearnerConfig:
    """Learner processes: placement, checkpoints, gradient sync (the algorithm's settings are elsewhere)."""

    instances: int = 1
    """learner processes; they sum gradients with torch.distributed, rank 0 publishes weights"""
    checkpoint_every: int = 20
    """updates between checkpoints (and one at shutdown)"""
    checkpoint_every_s: float = 60.0
    """seconds between checkpoints as well: a learner fault loses at most this much work, or checkpoint_every
    updates, whichever comes first"""
    device: str = "auto"
    """auto (CUDA when present, else CPU), cpu, cuda"""
    threads: int = 1
    """torch intra-op threads on CPU"""
    precision: Literal["auto", "fp32", "bf16"] = "auto"
    """matrix products of the update: fp32, or bf16 (torch.autocast; weights, Adam state and losses stay fp32;
    PPO only). auto: bf16 for PPO where the learner's device has bf16 matrix units (a CPU with AMX or AVX-512
    bf16, a CUDA GPU that supports bf16), else fp32; the learner logs which. On the 4-vehicle learning test's
    setting, seeds 0-5, bf16 and fp32 both reach 100 % arrivals (docs/training.md, "How reliably PPO learns
    the small scenario"); the update ran 1.57x faster in bf16 on an AMX Xeon. On a CPU without those units
    torch emulates bf16 products, 20-60x slower than fp32 (an AVX2-only EPYC), so auto keeps fp32 there and
    an explicit bf16 makes the learner warn. `optima bench learner` measures both on this machine"""
    dist_host: str = "127.0.0.1"
    """host of learner rank 0, where the torch.distributed rendezvous listens (compose: learner-0;
    Kubernetes: learner-0.learner)"""
    dist_port: int = 0
    """TCP port of the torch.distributed rendezvous on the first learner's host; 0: `optima train` picks a free
    one (written into the run's config.yaml)"""

    def __post_init__(self) -> None:
        check_types(self)
        if self.instances < 1 or self.checkpoint_every < 1 or self.threads < 1:
            raise ConfigError("learner: instances, checkpoint_every and threads must be >= 1")
        check_device("learner", self.device)
        if self.checkpoint_every_s <= 0:
            raise ConfigError(f"learner.checkpoint_every_s must be > 0, got {self.checkpoint_every_s}")
        check_host("learner.dist_host", self.dist_host)
        if not 0 <= self.dist_port < 65536:
            raise ConfigError(f"learner.dist_port must be a TCP port (0: pick a free one), got {self.dist_port}")


@dataclass(frozen=True)
class RunConfig:
    """One training run: name, budget, outputs."""

    name: str = "intersection-40"
    """run id (key-space chunk and folder name under runs_dir)"""
    runs_dir: str = "runs"
    """where runs are written"""
    budget: str = "60m"
    """training budget: wall-clock (90s, 20m, 1h) or samples consumed by the learners (500K, 8M; upper-case
    K/M/G), which makes runs comparable whatever the machine's load"""
    seed: int = 0
    """seed of model initialization and evaluation"""
    eval_episodes: int = 100
    """episodes of the final evaluation"""
    eval_envs: int = 100
    """environments stepped together during evaluation (one forward pass per step for all of them)"""
    evaluate: bool = True
    """end the run with the evaluation of its latest checkpoint (`optima experiment` turns it off: it picks the
    best checkpoint on episodes of its own, then evaluates that one)"""
    max_restarts: int = 3
    """restarts of one service instance (by the local launcher) before the run ends; 0: the first exit ends it"""
    restart_backoff_s: float = 1.0
    """wait before restarting a service that exited; doubled for each further restart of it, at most 30 s"""

    def __post_init__(self) -> None:
        check_types(self)
        parse_budget(self.budget)
        if self.max_restarts < 0 or self.restart_backoff_s < 0:
            raise ConfigError("run: max_restarts and restart_backoff_s must be >= 0")
        if not _RUN_NAME.match(self.name):
            raise ConfigError(f"run.name {self.name!r} must be letters, digits, '-' or '_' (it names a folder under "
                              "run.runs_dir and a Zenoh key chunk)")
        if self.eval_episodes < 1 or self.eval_envs < 1:
            raise ConfigError("run: eval_episodes and eval_envs must be >= 1")


@dataclass(frozen=True)
class MetricsConfig:
    """Each service's HTTP endpoint: Prometheus `/metrics` and the probes `/livez` and `/readyz`."""

    bind: str = "127.0.0.1"
    """address the endpoint binds (0.0.0.0 in a container, so the orchestrator and Prometheus reach it)"""
    port: int = -1
    """-1: any free port, reported by the service (the local default: runs never collide); 0: no endpoint;
    N: this port (in containers every service uses the same one; the local launcher, one host, gives the
    services N, N+1, ... in start order and prints them)"""
    liveness_timeout_s: float = 120.0
    """/livez fails when the service's main loop has not come round for this long"""

    def __post_init__(self) -> None:
        check_types(self)
        check_host("metrics.bind", self.bind)
        if not (self.port in (-1, 0) or 1 <= self.port <= 65535):
            raise ConfigError(f"metrics.port must be -1 (a free port), 0 (off) or a port in 1-65535, got {self.port}")
        if not self.liveness_timeout_s > 0:
            raise ConfigError(f"metrics.liveness_timeout_s must be > 0, got {self.liveness_timeout_s}")


@dataclass(frozen=True)
class OptimaConfig:
    """Everything a run needs; the same file drives local processes, compose and Kubernetes."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    transport: TransportConfig = field(default_factory=TransportConfig)
    actor: ActorConfig = field(default_factory=ActorConfig)
    inference: InferenceConfig = field(default_factory=InferenceConfig)
    buffer: BufferConfig = field(default_factory=BufferConfig)
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    ddpg: DDPGConfig = field(default_factory=DDPGConfig)
    run: RunConfig = field(default_factory=RunConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)

    def __post_init__(self) -> None:
        check_types(self)
        if any(n > self.scenario.num_vehicles for n in self.actor.vehicle_curriculum):
            raise ConfigError(f"actor.vehicle_curriculum: at most scenario.num_vehicles "
                              f"({self.scenario.num_vehicles}) per stage, got {list(self.actor.vehicle_curriculum)}")
        if self.learner.precision == "bf16" and self.algo.name != "ppo":
            raise ConfigError(f"learner.precision bf16 is implemented for ppo only, not {self.algo.name}")

    @property
    def algorithm(self):
        """The selected algorithm's own section (PPOConfig, SACConfig or DDPGConfig)."""
        return getattr(self, self.algo.name)

    @property
    def batch_agent_steps(self) -> int:
        """Agent-steps of one training batch over all learners (on-policy: sequences x horizon)."""
        if self.algo.name == "ppo":
            return self.buffer.batch_sequences * self.actor.segment_horizon
        return self.algorithm.batch_size * self.algorithm.updates_per_batch * self.learner.instances




def load_config(path: str | list[str] | tuple[str, ...] | None = None,
                overrides: list[str] | tuple[str, ...] = (), text: str | None = None) -> OptimaConfig:
    """YAML `text`, else the file at `path`, else the embedded default (configs/local.yaml), plus overrides.

    `path` may be several files: each later one is merged into the ones before, key by key within each section
    (compose and Kubernetes mount the one config file and a small placement file beside it)."""
    from importlib import resources

    if text is not None:
        data = _parse_yaml(text, "text")
    elif path is None:
        data = _parse_yaml(resources.files("optima").joinpath("configs/local.yaml").read_text(), "local.yaml")
    else:
        data = {}
        for one in [path] if isinstance(path, str) else path:
            try:
                with open(one) as f:
                    layer = _parse_yaml(f.read(), one)
            except OSError as exc:
                raise ConfigError(f"config file {one}: {exc.strerror}") from None
            data = _merge(data, layer)
    return from_dict(OptimaConfig, apply_overrides(data, list(overrides)))


def _parse_yaml(text: str, name: str) -> dict:
    import yaml

    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" line {where.line + 1}" if where is not None else ""
        raise ConfigError(f"config {name} is not valid YAML{line}: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config {name} must be a mapping of sections")
    return data


def _merge(base: dict, layer: dict) -> dict:
    out = dict(base)
    for key, value in layer.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def dump_config(config: OptimaConfig) -> str:
    import yaml

    return yaml.safe_dump(to_dict(config), sort_keys=False)


__all__ = ["ConfigError", "ScenarioConfig", "TransportConfig", "ActorConfig", "InferenceConfig", "BufferConfig",
           "LearnerConfig", "MetricsConfig", "AlgoConfig", "PPOConfig", "SACConfig", "DDPGConfig", "RunConfig", "OptimaConfig", "from_dict", "to_dict", "load_config", "dump_config",
           "parse_duration", "parse_budget", "Budget", "apply_overrides", "parse_value", "CRASH_MODES", "ALGORITHMS", "POLICIES"]
