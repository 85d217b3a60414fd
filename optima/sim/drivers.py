"""Who drives each vehicle slot: the learning policy (the slot is an agent), or a controller inside the
simulator (the slot is traffic). `IntersectionVecEnv.drivers` holds one code per slot; a step takes the
policy's actions for its agents and each controller's for its own slots, and only the agents appear in
`active`, `terminated`, `truncated`, rewards and costs. Every vehicle, whoever drives it, moves, touches,
arrives and leaves the road alike, and counts in the episode metrics.
"""

from __future__ import annotations

import numpy as np

from optima.sim.config import ScenarioConfig
from optima.sim.obs import ObservationLayout
from optima.sim.physics import speed_throttle

POLICY, SCRIPTED, HUMAN = 0, 1, 2
DRIVERS = ("policy", "scripted", "human")
"""the codes' names, by code. A human slot is driven by highway-env's IDM model (optima/sim/human.py), whose
commands the step computes from the scene itself, in physical units"""


def checked_drivers(drivers, num_envs: int, num_vehicles: int) -> np.ndarray:
    """[E, N] driver codes from one code, one per slot [N] or one per env and slot [E, N]; names the problem."""
    codes = np.asarray(drivers)
    if not np.issubdtype(codes.dtype, np.integer):
        raise TypeError(f"drivers must be integer codes {dict(enumerate(DRIVERS))}, got dtype {codes.dtype}")
    try:
        codes = np.broadcast_to(codes, (num_envs, num_vehicles))
    except ValueError:
        raise ValueError(f"drivers must have shape ({num_vehicles},) or ({num_envs}, {num_vehicles}), "
                         f"got {codes.shape}") from None
    if codes.size and (codes.min() < 0 or codes.max() >= len(DRIVERS)):
        raise ValueError(f"drivers must be codes in {dict(enumerate(DRIVERS))}, got {sorted(set(codes.flat))}")
    return codes.astype(np.int8)


def follow_route(cfg: ScenarioConfig, layout: ObservationLayout, observation: np.ndarray,
                 target_speed: float = 8.0, brake_distance: float = 8.0) -> np.ndarray:
    """[steering, throttle] per vehicle from its observation: pure pursuit on the first route point (5 m ahead),
    cruise control, braking for lidar hits in front.

    The arc through the route point has curvature 2 y / d^2 in the ego frame; the kinematic bicycle (reference
    point at the centre) drives curvature sin(beta) / (L / 2) with tan(beta) = tan(delta) / 2, which gives the
    steering angle. A short lookahead keeps the vehicle on tight right turns instead of cutting the kerb.
    """
    o = observation
    points = o[..., layout.route_points] * 20.0
    # the kinematic bicycle moves along heading + beta: pursue the point in the frame of the velocity
    beta_now = np.arctan(0.5 * np.tan(o[..., layout.ego][..., 1] * cfg.max_steering))
    c, s = np.cos(beta_now), np.sin(beta_now)
    px = c * points[..., 0] + s * points[..., 1]
    py = -s * points[..., 0] + c * points[..., 1]
    curvature = 2.0 * py / np.maximum(px * px + py * py, 1e-6)
    beta = np.arcsin(np.clip(curvature * cfg.vehicle_length / 2, -1.0, 1.0))
    steering = np.clip(np.arctan(2.0 * np.tan(beta)) / cfg.max_steering, -1.0, 1.0)
    speed = o[..., layout.ego][..., 0] * cfg.max_speed
    lidar = o[..., layout.lidar] * cfg.lidar_range
    front = lidar[..., np.r_[0:3, cfg.lidar_beams - 2:cfg.lidar_beams]].min(axis=-1)
    target = np.where(front < brake_distance + cfg.vehicle_length / 2, 0.0, target_speed)
    if cfg.throttle != "acceleration":
        throttle = speed_throttle(cfg, target)
    else:
        throttle = np.clip((target - speed) / 2.0, -1.0, 1.0)
    return np.stack([steering, throttle], axis=-1)


def drive(cfg: ScenarioConfig, layout: ObservationLayout, drivers: np.ndarray, policy_action: np.ndarray,
          observation: np.ndarray) -> np.ndarray:
    """Every slot's action: the policy's where it drives, each controller's (from the slot's latest
    observation) elsewhere."""
    if not (drivers == SCRIPTED).any():
        return policy_action
    return np.where((drivers == SCRIPTED)[..., None], follow_route(cfg, layout, observation), policy_action)


class Roster:
    """Who drives which slot, episode by episode, for E scenes of N slots: the codes set from outside (they
    hold across resets), each episode's codes (with `human_vehicles` of the spawned policy slots drawn human
    at its reset), the agents among them, and each slot's class for the per-class metrics: its policy group
    (several policies in one scene, dealt out at random each episode; one group, `cav`, by default), then the
    humans, -1 for scripted traffic."""

    def __init__(self, num_envs: int, num_vehicles: int, human_vehicles: int):
        self.num_envs, self.num_vehicles, self.human_vehicles = num_envs, num_vehicles, human_vehicles
        self.set_codes = np.full((num_envs, num_vehicles), POLICY, dtype=np.int8)
        self.codes = self.set_codes.copy()
        self.agents = self.codes == POLICY
        self.labels = np.zeros((num_envs, num_vehicles), dtype=np.int64)
        self.groups: tuple[tuple[str, int], ...] = ()

    def assign(self, codes) -> None:
        self.set_codes = checked_drivers(codes, self.num_envs, self.num_vehicles).copy()
        self.codes = self.set_codes.copy()
        self.agents = self.codes == POLICY

    def set_groups(self, groups) -> tuple[str, ...]:
        """(name, vehicles) per policy group, their counts adding up to the episode's policy vehicles; returns
        the class names (the groups', then 'human'; none: ())."""
        groups = tuple((str(name), int(count)) for name, count in groups)
        names = [name for name, _ in groups]
        agents = self.num_vehicles - self.human_vehicles
        if len(set(names)) < len(names) or "human" in names or any(c < 1 for _, c in groups):
            raise ValueError(f"policy_groups: names must be distinct and not 'human', counts >= 1; got {groups}")
        if groups and sum(c for _, c in groups) != agents:
            raise ValueError(f"policy_groups: the counts add up to {sum(c for _, c in groups)}, but an episode "
                             f"has {agents} policy vehicles ({self.num_vehicles} - scenario.human_vehicles)")
        self.groups = groups
        return tuple(names) + ("human",) if groups else ()

    @property
    def classes_measured(self) -> bool:
        """Whether the per-class metrics are kept: humans drive somewhere, or several policies do."""
        return bool(self.groups) or bool((self.codes == HUMAN).any())

    def draw(self, e: int, present: np.ndarray, rng: np.random.Generator) -> None:
        """Env e's episode: the set codes, `human_vehicles` of its present policy slots made human (no draw at
        0, so that an all-agent scene's episodes are what they were), then its classes."""
        self.codes[e] = self.set_codes[e]
        if self.human_vehicles:
            candidates = np.flatnonzero((self.set_codes[e] == POLICY) & present)
            chosen = rng.choice(candidates, size=min(self.human_vehicles, candidates.size), replace=False)
            self.codes[e, chosen] = HUMAN
        self.agents[e] = self.codes[e] == POLICY
        self.label(e, rng)

    def label(self, e: int, rng: np.random.Generator) -> None:
        codes, labels = self.codes[e], self.labels[e]
        labels[:] = np.where(codes == HUMAN, max(len(self.groups), 1), np.where(codes == POLICY, 0, -1))
        if self.groups:
            slots = rng.permutation(np.flatnonzero(codes == POLICY))
            edges = np.cumsum([0] + [count for _, count in self.groups])
            for g in range(len(self.groups)):
                labels[slots[edges[g]:edges[g + 1]]] = g
