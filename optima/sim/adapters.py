"""Ecosystem adapters over the batched core: PettingZoo ParallelEnv, a Gymnasium Env and a Gymnasium VectorEnv."""

from __future__ import annotations

import functools

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from pettingzoo import ParallelEnv

from optima.sim.config import ScenarioConfig
from optima.sim.core import IntersectionVecEnv, StepResult


def _observation_space(env: IntersectionVecEnv) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=(env.observation_size,), dtype=np.float32)


ACTION_SPACE = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


class IntersectionParallelEnv(ParallelEnv):
    """One `intersection-40` environment; agents `vehicle_<i>` leave `agents` when their vehicle is done."""

    metadata = {"name": "optima_intersection_v0", "render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, config: ScenarioConfig | None = None, **overrides):
        self.core = IntersectionVecEnv(config, num_envs=1, **overrides)
        self.render_mode = render_mode
        self.possible_agents = [f"vehicle_{i}" for i in range(self.core.num_vehicles)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._last: StepResult | None = None
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(self.core.global_state_size,), dtype=np.float32)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        return _observation_space(self.core)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Box:
        return ACTION_SPACE

    def reset(self, seed: int | None = None, options: dict | None = None):
        self._last = self.core.reset(seed=seed)
        # the policy's vehicles of this episode: not the humans, not the slots a smaller spawn leaves empty
        self.agents = [a for a in self.possible_agents if self._last.active[0, self._index[a]]]
        obs = {a: self._last.observation[0, self._index[a]] for a in self.agents}
        return obs, {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]):
        if not self.agents:
            raise RuntimeError("the episode is over: call reset()")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions for agents that are not live: {sorted(unknown)}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for live agent(s) {missing}: every live agent acts each step")
        batch = np.zeros((1, self.core.num_vehicles, 2))
        for agent, action in actions.items():
            a = np.asarray(action, dtype=np.float64)
            if a.shape != (2,):
                raise ValueError(f"action of {agent} must have shape (2,) [steering, throttle], got {a.shape}")
            batch[0, self._index[agent]] = a
        res = self.core.step(batch)
        self._last = res
        done_env = bool(res.env_done[0])
        observation = res.final_observation if done_env else res.observation
        acting = self.agents
        out_obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for agent in acting:
            i = self._index[agent]
            out_obs[agent] = observation[0, i]
            rewards[agent] = float(res.reward[0, i])
            terms[agent] = bool(res.terminated[0, i])
            truncs[agent] = bool(res.truncated[0, i])
            infos[agent] = {"reward_terms": {k: float(v[0, i]) for k, v in res.reward_terms.items()},
                            "cost": float(res.cost[0, i]), **{k: v[0, i].item() for k, v in res.events.items()}}
            if done_env:
                infos[agent]["episode_metrics"] = res.episode_metrics[0]
        self.agents = [] if done_env else [a for a in acting if res.active[0, self._index[a]]]
        return out_obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        if self._last is None:
            raise RuntimeError("call reset() first")
        return self._last.global_state[0]

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from optima.sim.render import draw_frame

        return np.asarray(draw_frame(self.core, env_index=0).convert("RGB"))

    def close(self) -> None:
        pass


class VehicleSlotVectorEnv(VectorEnv):
    """E environments x N vehicle slots = E*N single-agent sub-environments sharing one policy.

    Same-step autoreset. A slot whose vehicle finishes reports terminated (its last observation in
    infos['final_obs']), then pads with zero observations and zero reward (infos['active'] False) until its
    environment resets; that padding episode ends with truncated=True at the reset. infos['cost'] is each
    slot's safety cost of the step.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, config: ScenarioConfig | None = None, **overrides):
        self.core = IntersectionVecEnv(config, num_envs=num_envs, **overrides)
        self.num_envs = num_envs * self.core.num_vehicles
        self.single_observation_space = _observation_space(self.core)
        self.single_action_space = ACTION_SPACE
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._active = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        res = self.core.reset(seed=seed)
        self._active = res.active.reshape(-1).copy()
        return res.observation.reshape(self.num_envs, -1), {"active": self._active.copy()}

    def step(self, actions):
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        res = self.core.step(a.reshape(self.core.num_envs, self.core.num_vehicles, 2))
        was_active = self._active
        env_done = np.repeat(res.env_done, self.core.num_vehicles)
        terminated = res.terminated.reshape(-1)
        truncated = res.truncated.reshape(-1) | (env_done & ~was_active)
        infos: dict = {"active": res.active.reshape(-1).copy(), "acted": was_active.copy(),
                       "cost": res.cost.reshape(-1).copy()}
        ended = terminated | truncated
        observation = res.observation.reshape(self.num_envs, -1).copy()
        if ended.any():
            last = res.final_observation if res.final_observation is not None else res.observation
            final = np.where(env_done[:, None], last.reshape(self.num_envs, -1), observation)
            infos["final_obs"] = np.where(ended[:, None], final, 0.0).astype(np.float32)
            infos["_final_obs"] = ended
            observation[ended & ~env_done] = 0.0  # the slot pads until its environment resets
        if res.episode_metrics:
            infos["episode_metrics"] = res.episode_metrics
        self._active = res.active.reshape(-1).copy()
        return observation, res.reward.reshape(-1), terminated, truncated, infos

    def close_extras(self, **kwargs) -> None:
        pass



class IntersectionEnv(gymnasium.Env):
    """One `intersection-40` environment as one Gymnasium agent controlling every vehicle (the CTCE view):
    observation [N, O], action [N, 2] (rows of vehicles that are done are ignored), reward the sum of the
    vehicles' rewards; per-vehicle rewards, the active mask, the step's safety cost summed over the vehicles
    (`cost`, the Safety-Gymnasium key) and, at the end, the episode metrics in `info`.
    What `gymnasium.make("optima/Intersection40-v0")` returns; `make_vec` gives the per-vehicle-slot vector env.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, config: ScenarioConfig | None = None, **overrides):
        self.core = IntersectionVecEnv(config, num_envs=1, **overrides)
        n = self.core.num_vehicles
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n, self.core.observation_size), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n, 2), dtype=np.float32)
        self.render_mode = render_mode

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        res = self.core.reset(seed=seed)
        return res.observation[0], {"active": res.active[0].copy()}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape} (vehicles, [steering, throttle]), "
                             f"got {a.shape}")
        res = self.core.step(a[None])
        done = bool(res.env_done[0])
        observation = (res.final_observation if done else res.observation)[0]
        info = {"rewards": res.reward[0].copy(), "active": res.active[0].copy(), "cost": float(res.cost[0].sum())}
        if done:
            info["episode_metrics"] = res.episode_metrics[0]
        horizon = bool(res.truncated[0].any())
        return observation, float(res.reward[0].sum()), done and not horizon, done and horizon, info

    def render(self):
        from optima.sim.render import draw_frame

        return np.asarray(draw_frame(self.core, env_index=0).convert("RGB"))
