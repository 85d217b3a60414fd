"""The batched `intersection-40` environment: E environments x N vehicles as arrays.

`reset(seed)` and `step(actions[E, N, 2])`; finished environments reset automatically (their last
observation and episode metrics come back in the step result). A done vehicle's slot stays in the arrays,
masked by `active`. The same logic drives the fast backend and the highway-env reference backend; only the
physics object differs.
"""

from __future__ import annotations

import math

from dataclasses import dataclass, field

import numpy as np

from optima.sim.config import ScenarioConfig
from optima.sim.costs import cost_of, travel_of
from optima.sim import kernels, obs
from optima.sim.drivers import HUMAN, Roster, drive
from optima.sim.human import HumanDrivers
from optima.sim.geometry import Intersection, build_intersection, sample_spawn
from optima.sim.metrics import CLASSES, ClassMetrics, EpisodeMetrics
from optima.sim.physics import FastPhysics, Geometry, VehicleState, throttle_acceleration
from optima.sim.rules import RULES, PairState, assign_fault

REWARD_TERMS = ("progress", "speed", "arrival", "crash", "out_of_road", "safe_distance", "smoothness", "svo")
EXIT_SEGMENT = 2
CONTACT_SKIN = 1e-3  # metres left between separated vehicles, so a resolved contact does not read as touching


@dataclass
class StepResult:
    """One batched transition. Per-agent arrays are [E, N]; `active` says which agents act next."""

    observation: np.ndarray  # [E, N, O] float32
    neighbours: np.ndarray  # [E, N, k, 7] float32
    neighbour_index: np.ndarray  # [E, N, k] int64, -1 = none
    global_state: np.ndarray  # [E, N * 10] float32
    active: np.ndarray  # [E, N] bool
    reward: np.ndarray  # [E, N] float32, 0 for agents that did not act
    reward_terms: dict[str, np.ndarray]
    cost: np.ndarray  # [E, N] float32: the safety cost of the step (cost_of), 0 for agents that did not act
    travel: np.ndarray  # [E, N] float32: the step's travel time (travel_of), 0 for agents that did not act
    terminated: np.ndarray  # [E, N] bool: the agent finished this step (arrived, crashed-out, off-road-out)
    truncated: np.ndarray  # [E, N] bool: the horizon cut the agent off
    env_done: np.ndarray  # [E] bool: the environment finished this step and was reset
    final_observation: np.ndarray | None = None  # [E, N, O] last observation of finished envs (rows env_done)
    episode_metrics: dict[int, dict[str, float]] = field(default_factory=dict)
    events: dict[str, np.ndarray] = field(default_factory=dict)  # per-agent arrived/crash/out_of_road


def progress_limit(cfg: ScenarioConfig) -> float:
    """The most progress one step can count [m]: a jump between route segments is not progress."""
    return cfg.max_speed / cfg.policy_frequency + 1.0


def route_reach(cfg: ScenarioConfig) -> float:
    """More than the progress a vehicle can make along its route, forwards or back, in one episode [m]: the two
    arms, a half circle around the box's corner and one step's clip (what an exit's forfeit can give back)."""
    box = cfg.corner_radius + 2 * cfg.lanes_per_direction * cfg.lane_width
    return cfg.approach_length + cfg.exit_length + math.pi * box + progress_limit(cfg)


def reward_bound(cfg: ScenarioConfig) -> float:
    """No vehicle's reward of one step can exceed this in magnitude, whatever happens (each term at its
    extreme, every other vehicle in contact at twice the crash penalty, SVO mixing at its gain); a received
    reward beyond it cannot have come from this scenario."""
    own = (abs(cfg.reward_progress) * progress_limit(cfg)
           + abs(cfg.reward_speed) * max(1.0, -cfg.min_speed / cfg.max_speed) + abs(cfg.reward_arrival)
           + 2.0 * abs(cfg.penalty_crash) * (cfg.num_vehicles - 1) + abs(cfg.penalty_in_contact)
           + abs(cfg.penalty_out_of_road)
           + abs(cfg.safe_distance_coef) + abs(cfg.penalty_action_change) * 8.0
           + cfg.out_of_road_forfeit * abs(cfg.reward_progress) * route_reach(cfg))
    gain = abs(math.cos(cfg.svo_phi)) + abs(math.sin(cfg.svo_phi)) if cfg.svo else 1.0
    return own * gain


class IntersectionVecEnv:
    """E independent `intersection-40` environments stepped together."""

    def __init__(self, config: ScenarioConfig | None = None, num_envs: int = 1, backend: str = "optima",
                 **overrides):
        cfg = (config or ScenarioConfig())
        if overrides:
            cfg = cfg.replace(**overrides)
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.config, self.num_envs, self.num_vehicles = cfg, num_envs, cfg.num_vehicles
        self.geo: Intersection = build_intersection(cfg)
        self.layout = obs.ObservationLayout.of(cfg)
        self.physics = _make_physics(backend, self.geo, num_envs)
        self.state = VehicleState.empty(num_envs, cfg.num_vehicles)
        self.metrics = EpisodeMetrics(num_envs, cfg.num_vehicles)
        self.class_metrics = ClassMetrics(num_envs, cfg.num_vehicles)  # mixed traffic: per class, when humans drive
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self._spawn_vehicles = cfg.num_vehicles
        self._rngs = [np.random.default_rng(s) for s in np.random.SeedSequence().spawn(num_envs)]
        self._geo: Geometry | None = None  # the latest observation's geometry: the state as it is until a step
        self._earned = np.zeros((num_envs, cfg.num_vehicles))  # progress reward so far this episode (the forfeit)
        self._front = _front_beams(cfg)
        self.roster = Roster(num_envs, cfg.num_vehicles, cfg.human_count)
        self.humans = HumanDrivers(self.geo.routes.segments, num_envs, cfg.num_vehicles, cfg.policy_frequency,
                                   cfg.human_target_speed, cfg.human_lateral_acceleration, cfg.vehicle_length,
                                   cfg.vehicle_width, cfg.lane_width, cfg.human_randomize)
        self._observation: np.ndarray | None = None  # the latest, which the simulator's own drivers read
        self._started = False

    # sizes -----------------------------------------------------------------------------------------
    @property
    def observation_size(self) -> int:
        return self.layout.size

    @property
    def global_state_size(self) -> int:
        return self.num_vehicles * len(obs.GLOBAL_FEATURES)

    @property
    def neighbour_shape(self) -> tuple[int, int]:
        return (self.config.neighbours, len(obs.neighbour_features(self.config)))

    @property
    def spawn_vehicles(self) -> int:
        """Vehicles placed at each reset, the first in spawn order (the nearest slots of every lane); the other
        slots stay empty. A curriculum lowers it; a change applies from each environment's next reset."""
        return self._spawn_vehicles

    @spawn_vehicles.setter
    def spawn_vehicles(self, count: int) -> None:
        if not 1 <= count <= self.num_vehicles:
            raise ValueError(f"spawn_vehicles must be in [1, {self.num_vehicles}], got {count}")
        self._spawn_vehicles = count

    @property
    def spawned(self) -> np.ndarray:
        """Vehicles placed at the start of each environment's current episode (read-only view)."""
        view = self.metrics.vehicles.view()
        view.flags.writeable = False
        return view

    @property
    def drivers(self) -> np.ndarray:
        """Who drives each slot [E, N] this episode (optima.sim.drivers: POLICY, the default, makes it an agent;
        SCRIPTED the route follower; HUMAN the IDM driver). Set with one code, one per slot [N] or [E, N]; it
        holds across resets, where scenario.human_vehicles of the spawned policy slots are drawn to be human
        for the episode (read-only view)."""
        view = self.roster.codes.view()
        view.flags.writeable = False
        return view

    @drivers.setter
    def drivers(self, codes) -> None:
        self.roster.assign(codes)

    @property
    def policy_groups(self) -> tuple[tuple[str, int], ...]:
        """Several policies in one scene: (name, vehicles) per group; at each reset the episode's policy slots
        are dealt out at random in these numbers (`groups` tells which slot is whose), and the metrics come per
        group (`<name>_<metric>`, and the humans'). Empty (the default): one policy, its class `cav`."""
        return self.roster.groups

    @policy_groups.setter
    def policy_groups(self, groups) -> None:
        names = self.roster.set_groups(groups)
        self.class_metrics = ClassMetrics(self.num_envs, self.num_vehicles, names or CLASSES)

    @property
    def groups(self) -> np.ndarray:
        """Each slot's class this episode [E, N]: its policy group's index in `policy_groups` (or 0, the CAVs,
        without groups), the humans' after them, -1 for scripted traffic (read-only view)."""
        view = self.roster.labels.view()
        view.flags.writeable = False
        return view

    @property
    def class_names(self) -> tuple[str, ...]:
        """The classes `groups` indexes: the policy groups', then 'human' (without groups: 'cav', 'human')."""
        return self.class_metrics.names

    # api -------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> StepResult:
        self._rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(self.num_envs)]
        self.metrics.clear()  # an interrupted episode's sums must not leak into the next one
        self.class_metrics.clear()
        for e in range(self.num_envs):
            self._reset_env(e)
        self._started = True
        zb = np.zeros((self.num_envs, self.num_vehicles), dtype=bool)
        return self._kept(self._observe(self.physics.measure(self.state), self.state.alive, terminated=zb,
                                        truncated=zb, env_done=np.zeros(self.num_envs, dtype=bool)))

    def step(self, actions) -> StepResult:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        cfg, st = self.config, self.state
        stepped = self.roster.agents.copy()  # whose step this is: a reset below draws the next episode's
        measured_classes = self.roster.classes_measured
        action = drive(cfg, self.layout, self.roster.codes, self._validate(actions), self._observation)
        acted = st.alive.copy()  # every vehicle that moves this step, agent or traffic
        previous_s = self._geo.s_route
        change = np.square(action - st.last_action).sum(axis=-1)  # before last_action is overwritten
        st.last_action[acted] = action[acted]
        st.steering = np.where(acted, action[..., 0] * cfg.max_steering, st.steering)
        st.acceleration = np.where(acted, throttle_acceleration(cfg, action[..., 1], st.speed), 0.0)
        human = acted & (self.roster.codes == HUMAN)
        if human.any():  # in physical units, from the scene: not through the action's scaling
            steering, acceleration = self.humans.commands(st.x, st.y, st.heading, st.speed, st.route, st.present,
                                                          self._geo, human, self.steps)
            st.steering = np.where(human, steering, st.steering)
            st.acceleration = np.where(human, acceleration, st.acceleration)
        touched = np.zeros((self.num_envs, self.num_vehicles, self.num_vehicles), dtype=bool)

        def rigid_contacts(state) -> None:
            kernels.resolve_contacts(state.x, state.y, state.heading, state.speed, state.present,
                                     cfg.vehicle_length, cfg.vehicle_width, cfg.contact_restitution,
                                     cfg.contact_friction, cfg.contact_iterations, CONTACT_SKIN, touched)

        self.physics.integrate(st, acted | (st.halted & st.present),
                               after_substep=rigid_contacts if cfg.crash_mode == "rigid" else None)
        geo = self.physics.measure(st)
        self.steps += 1

        in_zone = (np.abs(st.x) <= self.geo.box_half) & (np.abs(st.y) <= self.geo.box_half) & st.present
        bounds = self.geo.routes.lateral_bounds[st.route]
        length = self.geo.routes.length[st.route]
        # on the exit carriageway, within the arrival zone: not past the lane's end, not off the road
        on_exit = acted & (geo.segment == EXIT_SEGMENT)
        arrived = (on_exit & (geo.s_route >= length - cfg.arrival_zone) & (geo.s_route <= length)
                   & (geo.lateral <= bounds[..., 0]) & (geo.lateral >= bounds[..., 1]))
        # past the end of its exit arm (either carriageway) without arriving, a vehicle has left the map: an
        # out-of-road step, and its episode ends; one off the road elsewhere is only off the road
        in_arm = (geo.lateral >= bounds[..., 1]) & (geo.lateral <= bounds[..., 0]
                                                     + cfg.lanes_per_direction * cfg.lane_width)
        left_map = on_exit & (geo.s_route > length) & in_arm & ~arrived
        off_road = (geo.off_road & acted) | left_map
        contact = geo.contact | touched
        crash_events, crash_pairs, crash_penalty, rule_counts = self._crashes(contact, geo, acted)

        crashed = acted & (crash_events > 0) & ~arrived
        if cfg.crash_mode == "stop":
            st.halted |= crashed
            st.alive &= ~crashed
        elif cfg.crash_mode == "remove":
            st.alive &= ~crashed
            st.present &= ~crashed
        st.arrived |= arrived
        leaving = arrived | left_map | (off_road & cfg.out_of_road_terminal)
        st.alive &= ~leaving
        st.present &= ~leaving
        st.zone_entry = np.where(np.isinf(st.zone_entry) & in_zone, self.steps[:, None], st.zone_entry)
        terminated = acted & ~st.alive
        horizon = self.steps >= cfg.horizon
        truncated = st.alive & horizon[:, None]
        env_done = ~st.alive.any(axis=1) | horizon
        st.alive &= ~truncated

        result = self._observe(geo, acted, terminated=terminated, truncated=truncated, env_done=env_done)
        lidar_norm = self._lidar_normalized
        front = lidar_norm[..., self._front].min(axis=-1)  # the nearest reading ahead, normalized
        exited = leaving & ~arrived  # left the road for good
        terms = self._rewards(geo, previous_s, acted, arrived, off_road, exited, crash_penalty,
                              front * cfg.lidar_range, change)
        self._earned += terms["progress"]
        result.reward_terms = {k: v.astype(np.float32) for k, v in terms.items()}
        result.reward = sum(terms.values()).astype(np.float32)
        result.cost = cost_of(cfg, acted & (crash_events > 0), off_road, truncated, acted & (st.speed < 0))
        result.travel = travel_of(cfg, acted, terminated & ~arrived, self.steps)
        measured = dict(
            acted=acted, speed=st.speed, acceleration=st.acceleration, in_zone=in_zone, present=st.present | leaving,
            front=front, limited=(lidar_norm >= 1.0).mean(axis=-1),
            in_contact=crash_events > 0, crash_pairs=crash_pairs, off_road=off_road, arrived_now=arrived,
            truncated_now=truncated, steps_now=self.steps, distance=geo.distance, rule_counts=rule_counts)
        self.metrics.record_step(**measured)
        if measured_classes:
            self.class_metrics.record_step(self.roster.labels, contact & (acted[:, :, None] | acted[:, None, :]),
                                           **measured)
        result.events = {"arrived": arrived, "crash": crash_events, "out_of_road": off_road}
        if env_done.any():
            result.final_observation = result.observation.copy()
            for e in np.flatnonzero(env_done):
                result.episode_metrics[int(e)] = self.metrics.finish(e)
                if measured_classes:
                    result.episode_metrics[int(e)].update(self.class_metrics.finish(e))
                self._reset_env(e)
            fresh = self._observe(self.physics.measure(st), st.alive, terminated=terminated,
                                  truncated=truncated, env_done=env_done)
            for name in ("observation", "neighbours", "neighbour_index", "global_state", "active"):
                getattr(result, name)[env_done] = getattr(fresh, name)[env_done]
        return self._kept(result, stepped)

    def place(self, env: int, *, x, y, heading, speed, route, present=None) -> StepResult:
        """Hand-build the scene of environment `env` (tests, scripted scenarios); absent slots leave it.

        Every other environment keeps its state; the episode of `env` restarts at step 0.
        """
        if not self._started:
            self.reset()
        st, n = self.state, self.num_vehicles
        present = np.ones(n, dtype=bool) if present is None else np.asarray(present, dtype=bool)
        for name, value in (("x", x), ("y", y), ("heading", heading), ("speed", speed)):
            getattr(st, name)[env] = np.broadcast_to(np.asarray(value, dtype=float), (n,))
        st.route[env] = np.broadcast_to(np.asarray(route, dtype=np.int64), (n,))
        for arr in (st.steering, st.acceleration, st.last_action):
            arr[env] = 0.0
        st.alive[env] = st.present[env] = present
        st.halted[env] = st.arrived[env] = st.touching[env] = False
        self._earned[env] = 0.0
        inside = (np.abs(st.x[env]) <= self.geo.box_half) & (np.abs(st.y[env]) <= self.geo.box_half)
        st.zone_entry[env] = np.where(inside & present, 0.0, np.inf)
        self.steps[env] = 0
        self.metrics.clear(env)
        self.metrics.vehicles[env] = int(present.sum())
        self._start_drivers(env, draw=False)  # the codes as set: a hand-built scene draws no humans
        self.physics.spawn(st, env)
        zb = np.zeros((self.num_envs, n), dtype=bool)
        return self._kept(self._observe(self.physics.measure(st), st.alive, terminated=zb, truncated=zb,
                                        env_done=np.zeros(self.num_envs, dtype=bool)))

    # internals -------------------------------------------------------------------------------------
    def _validate(self, actions) -> np.ndarray:
        expected = (self.num_envs, self.num_vehicles, 2)
        a = np.asarray(actions)
        if a.shape != expected:
            raise ValueError(f"actions must have shape {expected} (envs, vehicles, [steering, throttle]), "
                             f"got {a.shape}")
        if not np.issubdtype(a.dtype, np.floating):
            raise TypeError(f"actions must be a floating-point array, got dtype {a.dtype}")
        bad = ~np.isfinite(a).all(axis=-1) & self.state.alive & self.roster.agents  # traffic's rows are not read
        if bad.any():
            e, i = np.argwhere(bad)[0]
            raise ValueError(f"actions contain NaN or inf for {int(bad.sum())} active agent(s), "
                             f"first at env {e}, vehicle {i}: {a[e, i].tolist()}")
        return np.clip(np.where(np.isfinite(a), a, 0.0), -1.0, 1.0).astype(np.float64)

    def _kept(self, result: StepResult, stepped: np.ndarray | None = None) -> StepResult:
        """The result as the policy sees it: traffic's slots are not agents (no activity, ends, rewards or
        costs), and the latest observation kept for the simulator's own drivers. `stepped`: the agent slots of
        the step just taken (an env that reset drew its next episode's drivers; `active` is theirs)."""
        agents = self.roster.agents if stepped is None else stepped
        if agents.all() and self.roster.agents.all():
            self._observation = result.observation
            return result
        self._observation = result.observation.copy()  # the caller may change its arrays
        result.active &= self.roster.agents
        result.terminated, result.truncated = result.terminated & agents, result.truncated & agents
        only = lambda v: np.where(agents, v, np.zeros_like(v))
        result.reward, result.cost, result.travel = only(result.reward), only(result.cost), only(result.travel)
        result.reward_terms = {k: only(v) for k, v in result.reward_terms.items()}
        result.events = {k: only(v) for k, v in result.events.items()}
        return result

    def _reset_env(self, e: int) -> None:
        plan = sample_spawn(self.geo, self._rngs[e])
        st = self.state
        st.x[e], st.y[e], st.heading[e], st.speed[e], st.route[e] = plan.x, plan.y, plan.heading, plan.speed, plan.route
        for arr in (st.steering, st.acceleration, st.last_action):
            arr[e] = 0.0
        st.alive[e] = st.present[e] = np.arange(self.num_vehicles) < self.spawn_vehicles
        self.metrics.vehicles[e] = self.spawn_vehicles
        st.halted[e] = st.arrived[e] = st.touching[e] = False
        self._earned[e] = 0.0
        st.zone_entry[e] = np.inf
        self.steps[e] = 0
        self._start_drivers(e, draw=True)
        self.physics.spawn(st, e)

    def _start_drivers(self, e: int, draw: bool) -> None:
        """Env e's drivers and classes for its episode (the roster's draw, or with `draw` off its classes for
        the codes as they are), the humans' state, the class sums."""
        if draw:
            self.roster.draw(e, self.state.present[e], self._rngs[e])
        else:
            self.roster.label(e, self._rngs[e])
        if (self.roster.codes[e] == HUMAN).any():
            self.humans.reset(e, self._rngs[e])
        self.class_metrics.start(e, self.roster.labels[e], self.state.present[e])

    def _crashes(self, contact: np.ndarray, geo: Geometry, acted: np.ndarray):
        """Others in contact per agent, contacting pairs per env, crash penalty per agent and rule counts.

        The penalty is per step in contact, per other vehicle in contact per step, or per other vehicle newly
        in contact (crash_penalty_unit); with right_of_way it is assigned per pair (per new pair for onset): 2x
        to the at-fault vehicle, 0 to the other, 1x each when undetermined.
        """
        cfg, st = self.config, self.state
        events = contact.sum(axis=-1)
        onset = contact & ~st.touching
        st.touching = contact
        per_unit = {"vehicle_step": events > 0, "pair": events, "onset": onset.sum(axis=-1)}[cfg.crash_penalty_unit]
        penalty = per_unit * cfg.penalty_crash
        rule_counts = np.zeros((self.num_envs, len(RULES)))
        e, i, j = kernels.contact_pairs(contact, acted)
        pair_count = np.bincount(e, minlength=self.num_envs)
        if e.size:
            fault, rule = assign_fault(self._pairs(e, i, j, geo), cfg.lane_width, cfg.vehicle_width,
                                       cfg.right_of_way_rules)
            np.add.at(rule_counts, (e, rule), 1)
            if cfg.right_of_way:
                penalty = np.zeros_like(penalty)
                paid = onset[e, i, j] if cfg.crash_penalty_unit == "onset" else 1.0
                weight_i = paid * np.where(fault == -1, 1.0, np.where(fault == 0, 2.0, 0.0))
                weight_j = paid * np.where(fault == -1, 1.0, np.where(fault == 1, 2.0, 0.0))
                np.add.at(penalty, (e, i), weight_i * cfg.penalty_crash)
                np.add.at(penalty, (e, j), weight_j * cfg.penalty_crash)
        penalty = penalty + cfg.penalty_in_contact * (events > 0)
        return np.where(acted, events, 0), pair_count, np.where(acted, penalty, 0.0), rule_counts

    def _pairs(self, e: np.ndarray, i: np.ndarray, j: np.ndarray, geo: Geometry) -> PairState:
        """What the right-of-way rules read of vehicles i and j of environments e (a = i, b = j)."""
        st = self.state
        turn, arm = self.geo.routes.turn[st.route], self.geo.routes.entry_arm[st.route]
        return PairState(
            xa=st.x[e, i], ya=st.y[e, i], ha=st.heading[e, i], xb=st.x[e, j], yb=st.y[e, j], hb=st.heading[e, j],
            lateral_a=geo.lateral[e, i], lateral_b=geo.lateral[e, j], speed_a=st.speed[e, i],
            speed_b=st.speed[e, j], zone_entry_a=st.zone_entry[e, i], zone_entry_b=st.zone_entry[e, j],
            arm_a=arm[e, i], arm_b=arm[e, j], turn_a=turn[e, i], turn_b=turn[e, j])

    def _priority(self, index: np.ndarray, geo: Geometry) -> np.ndarray:
        """scenario.observe_priority per agent and neighbour slot ([E, N, k]): +1 where the rules would put the
        agent at fault if the two touched now, -1 the neighbour, 0 neither or no neighbour."""
        cfg = self.config
        e, i, k = np.nonzero(index >= 0)
        out = np.zeros(index.shape, dtype=np.float32)
        if e.size:
            fault, _ = assign_fault(self._pairs(e, i, index[e, i, k], geo), cfg.lane_width, cfg.vehicle_width,
                                    cfg.right_of_way_rules)
            out[e, i, k] = np.where(fault == 0, 1.0, np.where(fault == 1, -1.0, 0.0))
        return out

    def _rewards(self, geo: Geometry, previous_s, acted, arrived, off_road, exited, crash_penalty, ahead_m,
                 action_change) -> dict[str, np.ndarray]:
        cfg, st = self.config, self.state
        limit = progress_limit(cfg)
        progress = np.clip(geo.s_route - previous_s, -limit, limit)
        terms = {
            "progress": cfg.reward_progress * progress,
            "speed": cfg.reward_speed * st.speed / cfg.max_speed,
            "arrival": cfg.reward_arrival * arrived,
            "crash": -crash_penalty,
            "out_of_road": -cfg.penalty_out_of_road * off_road
                           - cfg.out_of_road_forfeit * (self._earned + cfg.reward_progress * progress) * exited,
            "safe_distance": np.zeros_like(progress),
            "smoothness": -cfg.penalty_action_change * action_change,
            "svo": np.zeros_like(progress),
        }
        if cfg.safe_distance:
            close = ahead_m < cfg.safe_distance_threshold  # ahead_m: metres to the nearest reading ahead
            terms["safe_distance"] = np.where(close, -cfg.safe_distance_coef * (cfg.safe_distance_threshold - ahead_m)
                                              / cfg.safe_distance_threshold, 0.0)
        terms = {k: np.where(acted, v, 0.0) for k, v in terms.items()}
        if cfg.svo:
            own = sum(terms.values())
            near = (geo.distance <= cfg.svo_radius) & acted[:, :, None] & acted[:, None, :]
            count = near.sum(axis=-1)
            mean = np.einsum("eij,ej->ei", near, own) / np.maximum(count, 1)
            mixed = np.cos(cfg.svo_phi) * own + np.sin(cfg.svo_phi) * np.where(count > 0, mean, own)
            terms["svo"] = np.where(acted, mixed - own, 0.0)
        return terms

    def _observe(self, geo: Geometry, observers, *, terminated, truncated, env_done) -> StepResult:
        """Observations of the current state; lidar also for `observers` that just finished (metrics)."""
        cfg, st, routes = self.config, self.state, self.geo.routes
        s, lat, lane_heading = geo.s_route, geo.lateral, geo.lane_heading
        self._geo = geo
        px, py = self.physics.route_points(st, s)
        lidar = self.physics.lidar(st, observers | st.alive)
        self._lidar_normalized = lidar / cfg.lidar_range
        observation = obs.build_observation(
            cfg, self.layout, speed=st.speed, steering=st.steering, heading=st.heading, lane_heading=lane_heading,
            lateral=lat, lateral_bounds=routes.lateral_bounds[st.route], last_action=st.last_action,
            turn=routes.turn[st.route], s_route=s, route_length=routes.length[st.route], route_px=px, route_py=py,
            x=st.x, y=st.y, lidar=lidar)
        observation[~(st.alive | observers)] = 0.0  # agents that finished now keep their last observation
        index = np.empty((self.num_envs, self.num_vehicles, cfg.neighbours), dtype=np.int64)
        kernels.nearest_neighbours(geo.distance, st.present, cfg.neighbour_radius, index)
        index[~st.alive] = -1
        neighbours = np.empty(index.shape + (len(obs.neighbour_features(cfg)),), dtype=np.float32)
        kernels.neighbour_features(index, st.x, st.y, st.heading, st.speed, cfg.neighbour_radius, cfg.max_speed,
                                   neighbours)
        if cfg.observe_human:  # the column after the kinematic ones, which the kernel left at 0 for no neighbour
            human = np.take_along_axis(self.roster.codes == HUMAN, np.maximum(index, 0).reshape(self.num_envs, -1),
                                       axis=1).reshape(index.shape)
            neighbours[..., len(obs.NEIGHBOUR_FEATURES)] = human & (index >= 0)
        if cfg.observe_priority:  # the last column
            neighbours[..., -1] = self._priority(index, geo)
        global_state = obs.build_global_state(cfg, x=st.x, y=st.y, heading=st.heading, speed=st.speed,
                                              turn=routes.turn[st.route], s_route=s,
                                              route_length=routes.length[st.route], present=st.present)
        zero = np.zeros((self.num_envs, self.num_vehicles), dtype=np.float32)
        return StepResult(observation=observation, neighbours=neighbours, neighbour_index=index,
                          global_state=global_state, active=st.alive.copy(), reward=zero,
                          reward_terms={t: zero for t in REWARD_TERMS}, cost=zero, travel=zero, terminated=terminated, truncated=truncated,
                          env_done=env_done)


def _front_beams(cfg: ScenarioConfig) -> np.ndarray:
    """The safe_distance_beams beams centred on the heading (beam 0 straight ahead): 10 -> -5..4."""
    half = cfg.safe_distance_beams // 2
    return np.arange(-half, cfg.safe_distance_beams - half) % cfg.lidar_beams


def _make_physics(backend: str, geo: Intersection, num_envs: int):
    if backend == "optima":
        return FastPhysics(geo, num_envs)
    if backend == "highway":
        from optima.sim.reference import HighwayPhysics  # the reference loads highway-env's vehicles: only when asked

        return HighwayPhysics(geo, num_envs)
    raise ValueError(f"unknown backend {backend!r} (expected 'optima' or 'highway')")
