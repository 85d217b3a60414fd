"""The per-step signals a constrained learner bounds beside the reward: the safety cost (contacts, exits,
timeouts, reversing) and the travel time, with the largest value one vehicle-step can take of each (what a receiver
checks them against)."""

from __future__ import annotations

import numpy as np

from optima.sim.config import ScenarioConfig


def cost_of(cfg: ScenarioConfig, in_contact: np.ndarray, off_road: np.ndarray, timed_out: np.ndarray,
            reversing: np.ndarray) -> np.ndarray:
    """The per-step safety cost a constrained learner bounds: 1 per vehicle-step in contact (so a scene's cost
    summed over an episode is its crash_vehicle metric), cost_out_of_road per out-of-road step, cost_timeout
    for a vehicle the horizon cuts off and cost_reverse per step a vehicle ends moving backwards."""
    return (in_contact.astype(np.float32) + np.float32(cfg.cost_out_of_road) * off_road
            + np.float32(cfg.cost_timeout) * timed_out + np.float32(cfg.cost_reverse) * reversing).astype(np.float32)


def cost_bound(cfg: ScenarioConfig) -> float:
    """No vehicle's cost of one step can exceed this; a received cost beyond it (or below 0) is a forgery."""
    return 1.0 + abs(cfg.cost_out_of_road) + abs(cfg.cost_timeout) + abs(cfg.cost_reverse)


def travel_of(cfg: ScenarioConfig, acted: np.ndarray, ended_early: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """The per-step travel time a lateness constraint bounds (ppo.travel_limit): 1 per step a vehicle acts, and
    for one whose episode ends without an arrival before the horizon (off the map, or out under crash_mode
    stop/remove) the steps left to the horizon, so that a vehicle-episode's travel sums to its steps to arrival,
    or to the horizon for one that never arrives: leaving is never a shortcut. `steps` [E]: steps taken."""
    left = np.maximum(cfg.horizon - steps, 0).astype(np.float32)[:, None]
    return (acted.astype(np.float32) + ended_early * left).astype(np.float32)


def travel_bound(cfg: ScenarioConfig) -> float:
    """No vehicle's travel of one step can exceed this (an exit at the first step)."""
    return float(cfg.horizon)
