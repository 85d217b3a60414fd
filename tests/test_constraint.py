"""Safety as a constraint: the per-step cost, the buffer's episode cost, the Lagrange multiplier and the
constrained advantage, each against a plain reference or a property it must have; sample budgets."""

import math

import numpy as np
import pytest
import torch

from optima.algos import (make_critic, make_learner, make_policy, make_store, policy_outputs, record_schema,
                          synthetic_batch)
from optima.algos.common import batch_from_arrays
from optima.algos.ppo.config import PPOConfig
from optima.algos.ppo.constraint import Multiplier, combine
from optima.algos.ppo.store import EpisodeMeasures
from optima.algos.schema import Dims, Measured, SegmentRecorder, step_values
from optima.app.train import stats_line
from optima.budget import parse_budget, schedule_fraction
from optima.config import ConfigError, OptimaConfig, from_dict, load_config
from optima.rl.checkpoint import CheckpointError, latest_checkpoint, load_module, restore, save_checkpoint
from optima.sim.core import IntersectionVecEnv
from optima.sim.costs import cost_bound
from optima.sim.scripted import route_follower
from services.learner.main import Progress
from services.learner.start import Start


def test_a_scenes_cost_summed_over_an_episode_is_its_crash_vehicle_plus_its_weighted_exits_timeouts_reverses():
    cfg = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 16, "horizon": 120, "cost_out_of_road": 2.5,
                                                "cost_timeout": 7.0, "cost_reverse": 0.5,
                                                "out_of_road_terminal": False}}).scenario
    env = IntersectionVecEnv(cfg, num_envs=4)
    res = env.reset(seed=3)
    rng = np.random.default_rng(0)
    totals, finished = np.zeros(4), {}
    while len(finished) < 4:
        res = env.step(rng.uniform(-1, 1, size=(4, 16, 2)))
        assert res.cost.dtype == np.float32 and res.cost.min() >= 0 and res.cost.max() <= cost_bound(cfg)
        totals += res.cost.sum(axis=1)
        for e, metrics in res.episode_metrics.items():
            finished.setdefault(e, (totals[e], metrics))
            totals[e] = 0.0
    checked = timeouts = reverses = 0
    for total, metrics in finished.values():
        expected = (metrics["crash_vehicle"] + 2.5 * metrics["out_of_road"] + 7.0 * metrics["timed_out"]
                    + 0.5 * metrics["reversing"])
        assert total == pytest.approx(expected, abs=1e-3)
        checked += expected > 0
        timeouts += metrics["timed_out"]
        reverses += metrics["reversing"]
    assert checked and timeouts and reverses  # random drivers touch, leave, run late and back up: not vacuous


def test_a_step_a_vehicle_ends_moving_backwards_costs_cost_reverse_and_nothing_else_changes():
    def scenario(cost_reverse):
        return from_dict(OptimaConfig, {"scenario": {"num_vehicles": 8, "horizon": 80,
                                                     "cost_reverse": cost_reverse}}).scenario
    priced, plain = IntersectionVecEnv(scenario(3.0), num_envs=3), IntersectionVecEnv(scenario(0.0), num_envs=3)
    priced.reset(seed=5), plain.reset(seed=5)
    rng = np.random.default_rng(1)
    reversing_steps = 0
    for _ in range(70):  # within the horizon: a scene's reset would replace the speeds the cost was read from
        actions = rng.uniform(-1, 1, size=(3, 8, 2))
        actions[..., 1] -= 0.5  # mostly braking: vehicles come to rest and back up
        alive = priced.state.alive.copy()
        a, b = priced.step(actions), plain.step(actions)
        reversing = alive & (priced.state.speed < 0)
        assert a.cost.max() <= cost_bound(priced.config)
        np.testing.assert_allclose(a.cost - b.cost, 3.0 * reversing, atol=1e-6)
        np.testing.assert_array_equal(a.reward, b.reward)  # a cost, not a reward term: the dynamics are untouched
        reversing_steps += int(reversing.sum())
    assert reversing_steps  # the braking drivers do reverse: the check is not vacuous


def test_a_vehicle_episodes_travel_is_its_steps_to_arrival_or_the_horizon():
    """The lateness constraint's per-step travel time (StepResult.travel) summed over a vehicle-episode: the
    steps it acted until it arrived, or (timed out, or off the map early) the horizon less its first step, so
    leaving the road is never a shortcut. Half the scenes follow their routes, half drive at random."""
    cfg = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 16, "horizon": 150}}).scenario
    env = IntersectionVecEnv(cfg, num_envs=4)
    res, rng = env.reset(seed=4), np.random.default_rng(2)
    running, acted_steps, first = np.zeros((4, 16)), np.zeros((4, 16)), np.full((4, 16), -1)
    clock, kinds = np.zeros(4, int), {"arrived": 0, "timed out": 0, "exited": 0}
    while min(kinds.values()) < 3:
        action = route_follower(env, res)
        action[2:] = rng.uniform(-1, 1, size=action[2:].shape)
        after = env.step(action)
        acted = res.active
        assert after.travel.dtype == np.float32 and (after.travel[~acted] == 0).all()
        first = np.where(acted & (first < 0), clock[:, None], first)
        running += after.travel
        acted_steps += acted
        for e, n in zip(*np.nonzero(acted & (after.terminated | after.truncated))):
            arrived = bool(after.events["arrived"][e, n])
            expected = acted_steps[e, n] if arrived else cfg.horizon - first[e, n]
            assert running[e, n] == expected, (e, n, arrived)
            kinds["arrived" if arrived else "timed out" if after.truncated[e, n] else "exited"] += 1
            running[e, n] = acted_steps[e, n] = 0
            first[e, n] = -1
        clock = np.where(after.env_done, 0, clock + 1)
        res = after


def episode_measures_reference(streams):
    """Every vehicle-episode's summed cost, whether it arrived and its summed travel time, one agent slot and
    one step at a time, in the order they end."""
    finished = []
    for stream in streams:
        running = {}
        for cost, travel, done, mask, arrived in stream:
            for t in range(cost.shape[0]):
                for n in range(cost.shape[1]):
                    if mask[t, n]:
                        c, d = running.get(n, (0.0, 0.0))
                        running[n] = (c + float(cost[t, n]), d + float(travel[t, n]))
                        if done[t, n]:
                            c, d = running.pop(n)
                            finished.append((c, bool(arrived[t, n]), d))
    return finished


def test_episode_measures_sum_each_vehicle_episode_across_segments_and_count_its_arrival():
    rng = np.random.default_rng(1)
    vehicles, horizon = 5, 7
    stream = []
    for _ in range(6):  # one stream of consecutive segments; episodes span segment boundaries
        mask = rng.random((horizon, vehicles)) < 0.9
        done = mask & (rng.random((horizon, vehicles)) < 0.15)
        stream.append((rng.integers(0, 3, (horizon, vehicles)).astype(np.float32),
                       rng.integers(1, 9, (horizon, vehicles)).astype(np.float32), done, mask,
                       rng.random((horizon, vehicles)) < 0.5))  # arrivals also where no episode ends: not counted
    measures = EpisodeMeasures(vehicles, window=1000)
    for cost, travel, done, mask, arrived in stream:
        measures.add(("a", 0), cost, travel, done, mask, arrived)
    expected = episode_measures_reference([stream])
    assert len(expected) > 5 and 0 < sum(a for _, a, _ in expected) < len(expected)
    assert sorted(measures.finished) == pytest.approx(sorted(c for c, _, _ in expected))
    assert measures.mean() == pytest.approx(np.mean([c for c, _, _ in expected]) * vehicles)
    assert measures.success() == pytest.approx(np.mean([a for _, a, _ in expected]))
    assert sorted(measures.travelled) == pytest.approx(sorted(d for _, _, d in expected))
    assert measures.measured().travel == pytest.approx(np.mean([d for _, _, d in expected]))


def test_episode_measures_keep_streams_apart_and_forget_beyond_the_window():
    measures = EpisodeMeasures(vehicles=2, window=2)  # the last 4 vehicle-episodes
    ones, done = np.ones((3, 2), np.float32), np.zeros((3, 2), bool)
    ended = done.copy()
    ended[2] = True
    measures.add(("a", 0), ones, ones, done, ~done, done)  # stream a: 3 steps so far
    measures.add(("b", 0), 5 * ones, ones, ended, ~done, ended)  # stream b: ends at 15 each, both arrive
    assert sorted(measures.finished) == [15.0, 15.0] and measures.success() == 1.0 and measures.travel() == 3.0
    measures.add(("a", 0), ones, ones, ended, ~done, done)  # stream a ends at 6 each, neither arrives
    assert sorted(measures.finished) == [6.0, 6.0, 15.0, 15.0] and measures.mean() == pytest.approx(2 * 10.5)
    assert measures.success() == 0.5 and measures.travel() == 4.5
    measures.add(("a", 0), ones, ones, ended, ~done, done)  # two more: the two oldest (b's) are forgotten
    assert sorted(measures.finished) == [3.0, 3.0, 6.0, 6.0] and measures.success() == 0.0
    empty = EpisodeMeasures(3, 4)
    assert math.isnan(empty.mean()) and math.isnan(empty.success()) and math.isnan(empty.travel())


def test_the_buffers_training_success_is_the_scenes_arrivals():
    """What the actor records of a scripted drive, through the buffer's store, counts every vehicle-episode
    once and its arrival as the episode metrics do (the success a constraint can wait for)."""
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 8, "horizon": 200},
                                      "buffer": {"cost_window_episodes": 1000}})
    env, store, schema = IntersectionVecEnv(config.scenario, num_envs=2), make_store(config), record_schema(config)
    res, success = env.reset(seed=5), []
    pending_ends, pending_arrivals = np.zeros(2), np.zeros(2)  # of each environment's episode still running
    while len(success) < 6:
        recorder = SegmentRecorder(schema)
        for _ in range(config.actor.segment_horizon):
            outputs = {"action": route_follower(env, res), **{k: np.zeros(res.active.shape, np.float32)
                                                              for k in policy_outputs(config)}}
            after = env.step(outputs["action"])
            recorder.record(step_values(res, outputs, 0, after))
            pending_ends += (after.terminated & res.active).sum(axis=1)
            pending_arrivals += after.events["arrived"].sum(axis=1)
            for e, metrics in after.episode_metrics.items():
                success.append(metrics["success_rate"])
                pending_ends[e] = pending_arrivals[e] = 0
            res = after
        tail = {f.name: np.zeros(res.active.shape, np.float32) for f in schema.tail_fields}
        for e, steps, tail_e in recorder.segments(tail):
            store.add(("a", e), {f.name: steps[f.name] for f in schema.of("agent")},
                      {f.name: steps[f.name] for f in schema.of("env")}, tail_e)
    assert 0.1 < np.mean(success) < 0.95  # some arrive, not all: the check can fail
    assert len(store.episodes.arrived) == 8 * len(success) + pending_ends.sum()
    assert sum(store.episodes.arrived) == pytest.approx(8 * sum(success) + pending_arrivals.sum())
    assert store.episodes.success() == pytest.approx(
        (8 * sum(success) + pending_arrivals.sum()) / (8 * len(success) + pending_ends.sum()))


def test_the_display_says_the_constraint_waits_until_it_starts():
    config = from_dict(OptimaConfig, {"ppo": {"constraint": "pid", "constraint_start_success": 0.8}})
    s = {"success_rate": 0.71, "crash_vehicle": 212.5, "updates": 1234, "version_gap": 1.4, "discarded": 0.01,
         "episode_cost": 1234.5, "cost_limit": 1000.0, "cost_multiplier": 0.0, "constraint_start": math.nan}
    waiting = stats_line(s, 10_432.0, config).splitlines()
    assert waiting[-1] == "pid constraint: episode cost 1234.5, limit 1000.0, waiting"
    started = stats_line({**s, "constraint_start": 0.31, "cost_multiplier": 2.5}, 10_432.0, config).splitlines()
    assert started[-1].endswith("multiplier 2.500")
    assert max(len(line) for line in waiting + started) <= 80


def test_the_constrained_advantage_weighs_cost_against_reward():
    m = Multiplier(PPOConfig(constraint="lagrangian", multiplier_init=3.0))
    a, c = torch.tensor([1.0, -2.0]), torch.tensor([0.5, 1.0])
    torch.testing.assert_close(combine(a, [(m.lam, c)]), (a - 3.0 * c) / 4.0)
    assert combine(a, [(m.lam, c)]) is not a
    assert combine(a, [(Multiplier(PPOConfig()).lam, c)]) is a


def test_the_entropy_bonus_is_divided_as_the_advantage_where_asked():
    """ppo.entropy_scale advantage: the bonus's gradient on the log-std shrinks with 1 + lambda as the
    advantage's does; fixed keeps ent_coef's."""
    grads = {}
    for scale in ("fixed", "advantage"):
        config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [8, 8]},
                                          "ppo": {"constraint": "pid", "ent_coef": 0.01, "entropy_scale": scale}})
        learner = make_learner(config, "cpu")
        learner.multiplier.value.fill_(9.0)
        batch = batch_from_arrays(*synthetic_batch(config, 32), "cpu")
        batch.agent["advantage"].zero_()  # no surrogate: the log-std's gradient is the bonus's alone
        batch.agent["cost_advantage"].zero_()
        learner.compute_gradients(batch)
        grads[scale] = learner.policy.log_std.grad.clone()
        assert learner.entropy_coefficient() == pytest.approx(0.01 / (10.0 if scale == "advantage" else 1.0))
    assert float(grads["fixed"].abs().min()) > 0
    torch.testing.assert_close(grads["advantage"], grads["fixed"] / 10.0)
    both = make_learner(from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "ppo": {
        "constraint": "pid", "ent_coef": 0.01, "entropy_scale": "advantage", "travel_limit": 100.0}}), "cpu")
    both.multiplier.value.fill_(9.0)
    both.travel.value.fill_(5.0)
    assert both.entropy_coefficient() == pytest.approx(0.01 / 15.0)  # 1 + lambda + mu, as the advantage


def test_the_multiplier_travels_with_a_checkpoint(tmp_path):
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4},
                                      "ppo": {"constraint": "pid", "constraint_start_success": 0.5}})
    learner = make_learner(config, "cpu")
    for cost, success in ((80.0, 0.2), (60.0, 0.6), (40.0, 0.4)):
        learner.multiplier.update(cost, 0.5, success)
    state = {k: v.clone() for k, v in learner.multiplier.state_dict().items()}
    save_checkpoint(tmp_path, learner.modules, learner.optimizers, 3, {"algo": "ppo"})
    fresh = make_learner(config, "cpu")
    assert fresh.multiplier.lam == 0.0 and math.isnan(fresh.multiplier.start)
    restore(latest_checkpoint(tmp_path), fresh.modules, fresh.optimizers, "cpu")
    for key, value in state.items():
        torch.testing.assert_close(fresh.multiplier.state_dict()[key], value, equal_nan=True)
    assert fresh.multiplier.lam == learner.multiplier.lam > 0 and fresh.multiplier.start == 0.5


def test_a_checkpoint_from_before_the_start_on_success_resumes():
    """Checkpoints written before the multiplier had its start have no `started`: they load, the start not
    yet taken; any other missing tensor is still an error naming it."""
    state = {"value": torch.tensor(4.0, dtype=torch.float64), "integral": torch.tensor(3.0, dtype=torch.float64),
             "smoothed": torch.tensor(1.2, dtype=torch.float64)}
    m = Multiplier(PPOConfig(constraint="pid", constraint_delay=0.2))
    load_module(m, state, "an old checkpoint")
    assert m.lam == 4.0 and m.start == 0.2 and math.isnan(float(m.started))
    with pytest.raises(CheckpointError, match="missing \\['integral'\\]"):
        load_module(Multiplier(PPOConfig()), {k: v for k, v in state.items() if k != "integral"}, "a damaged one")


@pytest.mark.parametrize("text, seconds, samples", [("8M", math.inf, 8e6), ("500K samples", math.inf, 5e5),
                                                    ("1.5G", math.inf, 1.5e9), ("8m", 480.0, math.inf),
                                                    ("1h", 3600.0, math.inf), ("90", 90.0, math.inf)])
def test_a_budget_is_time_or_samples(text, seconds, samples):
    budget = parse_budget(text)
    assert (budget.seconds, budget.samples) == (seconds, samples)
    spent = 45.0 / seconds if seconds < math.inf else 4e5 / samples
    assert budget.fraction(45.0, 4e5) == pytest.approx(min(1.0, spent))


@pytest.mark.parametrize("text", ["soon", "0M", "-2M", "infm", "8X"])
def test_a_bad_budget_is_named(text):
    with pytest.raises(ConfigError, match="budget"):
        from_dict(OptimaConfig, {"run": {"budget": text}})
    with pytest.raises(ConfigError, match="^run.schedule: 'budget' .* or a horizon: budget"):
        from_dict(OptimaConfig, {"run": {"schedule": text}})


def test_a_schedule_horizon_keeps_the_stages_at_its_samples():
    budget, horizon = parse_budget("60M"), parse_budget("29M")
    assert schedule_fraction(budget, None, 0.0, 5.8e6) == pytest.approx(5.8 / 60)  # no horizon: the budget's
    assert schedule_fraction(budget, horizon, 0.0, 5.8e6) == pytest.approx(0.2)
    assert schedule_fraction(budget, horizon, 0.0, 40e6) == 1.0  # past the horizon: at the end
    # a time budget that a slow machine spends before the horizon: the clock leads, as without one
    assert schedule_fraction(parse_budget("60m"), horizon, 1800.0, 10e6) == pytest.approx(0.5)
    # the learner's clock and count, resumed from a checkpoint at 5.8M samples
    progress = Progress(Start(samples=5.8e6), publishes=True, world=1)
    assert progress.schedule_fraction(budget, horizon) == pytest.approx(0.2)
    assert progress.schedule_fraction(budget, None) == pytest.approx(5.8 / 60)
    # the embedded default's stages on a 60M budget: the constraint acts from 5.8M, at its limit from 10.15M
    default = load_config(None, ["run.budget=60M"])
    assert default.run.horizon() == horizon
    assert load_config(None, ["run.schedule=budget"]).run.horizon() is None  # stretched over any budget
    m = Multiplier(default.ppo)
    assert m.update(500.0, schedule_fraction(budget, horizon, 0.0, 5.7e6)) == 0.0
    assert not math.isfinite(float(m.smoothed))  # not begun: nothing measured against a limit
    m.update(500.0, schedule_fraction(budget, horizon, 0.0, 5.9e6))
    assert math.isfinite(float(m.smoothed))
    assert m.limit(schedule_fraction(budget, horizon, 0.0, 10.2e6)) == 25.0
    assert m.limit(schedule_fraction(budget, None, 0.0, 10.2e6)) > 900.0  # stretched: not begun


@pytest.mark.parametrize("key, value", [("cost_limit", 0.0), ("cost_limit", math.inf), ("pid_ema", 1.0),
                                        ("multiplier_init", -1.0), ("pid_ki", -0.1), ("constraint", "soft")])
def test_constraint_settings_are_checked(key, value):
    with pytest.raises(ConfigError, match=key if key != "constraint" else "ppo"):
        from_dict(OptimaConfig, {"ppo": {key: value}})


def test_the_lateness_constraint_has_a_multiplier_and_a_value_head_of_its_own(tmp_path):
    """ppo.travel_limit: a second multiplier on the buffer's travel time, the advantage (A - lambda A_cost -
    mu A_travel) / (1 + lambda + mu), a third critic head whose value loss trains, and both multipliers in a
    checkpoint; off, the policy and the checkpoint are what they were."""
    settings = {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [16, 16]},
                "ppo": {"constraint": "lagrangian", "multiplier_lr": 1.0, "cost_limit": 10.0, "travel_limit": 100.0,
                        "epochs": 1, "minibatches": 1}}
    config = from_dict(OptimaConfig, settings)
    learner = make_learner(config, "cpu")
    batch = batch_from_arrays(*synthetic_batch(config, 64), "cpu")
    stats = learner.update(batch, 0.5, Measured(cost=5.0, travel=200.0))  # the cost under its limit, travel over
    # its step is the cost's times ppo.travel_gain (10): multiplier_lr x (200 / 100 - 1) x 10
    assert learner.multiplier.lam == 0.0 and learner.travel.lam == pytest.approx(10.0)
    assert (stats["travel_multiplier"], stats["travel_limit"], stats["episode_travel"]) == (10.0, 100.0, 200.0)
    assert math.isfinite(stats["travel_value_loss"]) and "travel_explained_variance" in stats
    assert learner.policy.critic.outputs == 3
    save_checkpoint(tmp_path, learner.modules, learner.optimizers, 1, {"algo": "ppo"})
    fresh = make_learner(config, "cpu")
    restore(latest_checkpoint(tmp_path), fresh.modules, fresh.optimizers, "cpu")
    assert fresh.travel.lam == 10.0
    off = make_learner(from_dict(OptimaConfig, {**settings, "ppo": {**settings["ppo"], "travel_limit": 0.0}}), "cpu")
    assert off.travel is None and "travel_constraint" not in off.modules and off.policy.critic.outputs == 2
    assert "travel_multiplier" not in off.update(batch, 0.5, Measured(cost=5.0, travel=200.0))
    with pytest.raises(ConfigError, match="travel_limit"):
        from_dict(OptimaConfig, {"ppo": {"travel_limit": 100.0}})  # a multiplier needs a constraint to learn it


def test_the_travel_multipliers_gain_scales_every_term_of_its_pid():
    cfg = PPOConfig(constraint="pid")
    plain, scaled = Multiplier(cfg, 100.0), Multiplier(cfg, 100.0, gain=10.0)
    for travel in (160.0, 150.0, 170.0, 120.0, 90.0, 80.0, 130.0):
        assert scaled.update(travel, 0.5) == pytest.approx(10.0 * plain.update(travel, 0.5))
    assert plain.lam > 0


def test_the_constraints_advantage_divides_by_one_plus_every_multiplier():
    a, c, d = torch.tensor([1.0, -2.0]), torch.tensor([0.5, 1.0]), torch.tensor([-1.0, 3.0])
    torch.testing.assert_close(combine(a, [(2.0, c), (1.0, d)]), (a - 2.0 * c - d) / 4.0)
    torch.testing.assert_close(combine(a, [(0.0, c), (1.0, d)]), (a - d) / 2.0)
    assert combine(a, [(0.0, c), (0.0, d)]) is a


def test_the_buffer_computes_the_travel_advantage_only_for_its_constraint():
    """With ppo.travel_limit the travel time's GAE is computed against its critic's value; without, the
    batch carries zeros there (and the rest of it is the same)."""
    batches, configs = [], [from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4, "horizon": 40},
                                                      "ppo": {"constraint": "pid", "travel_limit": travel_limit}})
                            for travel_limit in (0.0, 300.0)]
    torch.manual_seed(0)
    critic = make_critic(configs[1], make_policy(configs[1]).eval())  # one critic's values for both
    for config in configs:
        store, schema, rng = make_store(config, critic), record_schema(config), np.random.default_rng(0)
        agent = {f.name: rng.normal(size=(16, *f.step_shape(Dims.of(config.scenario)))).astype(f.dtype)
                 for f in schema.of("agent")}
        agent.update(mask=np.ones((16, 4), bool), done=np.zeros((16, 4), bool), arrived=np.zeros((16, 4), bool),
                     travel=np.ones((16, 4), np.float32), cost=np.zeros((16, 4), np.float32))
        env = {f.name: np.zeros((16, *f.step_shape(Dims.of(config.scenario))), f.dtype) for f in schema.of("env")}
        tail = {f.name: np.zeros(f.step_shape(Dims.of(config.scenario)), f.dtype) for f in schema.tail_fields}
        while (taken := store.take_batch()) is None:
            store.add(("a", 0), agent, env, tail)
        batches.append(taken[0])
    off, on = batches
    assert not off["travel_advantage"].any() and not off["travel_returns"].any()
    assert on["travel_returns"].std() > 0 and np.isfinite(on["travel_advantage"]).all()
    np.testing.assert_array_equal(on["advantage"], off["advantage"])


def test_the_display_shows_the_lateness_constraint_beside_the_cost():
    config = from_dict(OptimaConfig, {"ppo": {"constraint": "pid", "travel_limit": 100.0}})
    s = {"success_rate": 0.71, "crash_vehicle": 212.5, "updates": 1234, "version_gap": 1.4, "discarded": 0.01,
         "episode_cost": 41.2, "cost_limit": 25.0, "cost_multiplier": 1.234, "constraint_start": 0.2,
         "episode_travel": 131.4, "travel_limit": 100.0, "travel_multiplier": 0.812}
    lines = stats_line(s, 10_432.0, config).splitlines()
    assert lines[-1] == "travel steps per vehicle 131, limit 100, multiplier 0.812"
    assert max(len(line) for line in lines) <= 80
    assert "travel" not in stats_line(s, 10_432.0, from_dict(OptimaConfig, {"ppo": {"constraint": "pid"}}))
