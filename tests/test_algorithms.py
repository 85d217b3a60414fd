"""SAC, DDPG, TD3, the replay store, CTCE pooling, inference batching and the learners' numerics, on tensors and
arrays alone (the record schema end to end: test_records.py)."""

import dataclasses
import math
import warnings

import numpy as np
import pytest
import torch

from optima.algos import (ALGORITHMS, REGISTERED, make_learner, make_policy, make_store, policy_outputs,
                          serving_precision, synthetic_batch)
from optima.algos.common import batch_from_arrays, clip_and_step
from optima.algos.ddpg.learner import actor_loss as dpg_loss
from optima.algos.ddpg.learner import critic_target as ddpg_target
from optima.algos.ddpg.learner import smallest, smoothed_target_action
from optima.algos.ppo.learner import LR_FACTOR_RANGE, LR_FACTOR_STEP, adapted_lr_factor, explained_variance
from optima.algos.sac.learner import actor_loss, critic_loss, critic_target, temperature_loss
from optima.algos.schema import Dims
from optima.config import OptimaConfig, from_dict
from optima.configtools import ConfigError
from optima.process import keep_freed_memory
from optima.rl.checkpoint import latest_checkpoint, restore, save_checkpoint
from optima.rl.nets import (BF16_ROWS, ActorBody, Critic, PolicySpec, Rows, Tanh, act_active, act_rows,
                            cpu_has_bf16_units, matmul_precision, polyak, resolve_precision, rows_from_arrays)
from optima.sim.core import IntersectionVecEnv
from optima.wire.codec import Sender, VersionGate
from optima.services.actor.main import expected_outputs, observation_request, parse_reply
from optima.services.inference.main import batch_rows, forward, parse_request, replies


def test_sac_critic_target_by_hand():
    target = critic_target(torch.tensor([1.0, 0.0]), torch.tensor([False, True]), torch.tensor([2.0, 5.0]),
                           torch.tensor([3.0, 1.0]), torch.tensor([-1.0, 0.5]), alpha=0.2, gamma=0.9)
    # 1 + 0.9 * (min(2, 3) - 0.2 * -1) = 2.98; a done step is its reward alone
    assert target.tolist() == pytest.approx([2.98, 0.0])
    assert float(critic_loss(torch.tensor([1.0, 2.0]), torch.tensor([0.0, 1.0]), torch.tensor([2.0, 0.0]), 2.0)) \
        == pytest.approx((1 + 4 + 4 + 1) / 2)
    assert float(actor_loss(torch.tensor([-1.0, -3.0]), torch.tensor([1.0, 2.0]), torch.tensor([0.0, 4.0]), 0.2,
                            2.0)) == pytest.approx(((-0.2 - 0.0) + (-0.6 - 2.0)) / 2)


def test_sac_temperature_loss_by_hand_and_its_direction():
    log_alpha = torch.tensor(math.log(0.2), requires_grad=True)
    loss = temperature_loss(log_alpha, torch.tensor([-1.0, -3.0]), target_entropy=-2.0, normalizer=2.0)
    assert float(loss.detach()) == pytest.approx(-0.2 * ((-1 - 2) + (-3 - 2)) / 2)
    loss.backward()
    # entropy (1 and 3) above the target (-2): the gradient is positive, so descent lowers alpha
    assert float(log_alpha.grad) == pytest.approx(0.8)


def test_ddpg_target_noise_and_deterministic_policy_gradient():
    smoothed = smoothed_target_action(torch.tensor([0.9, -0.2]), torch.tensor([3.0, -1.0]), std=0.2, clip=0.5)
    assert smoothed.tolist() == pytest.approx([1.0, -0.4])  # noise clipped to 0.5, action to [-1, 1]
    assert smoothed_target_action(torch.tensor([0.3]), torch.tensor([2.0]), std=0.0, clip=0.5).item() == \
        pytest.approx(0.3)  # std 0 is plain DDPG
    assert ddpg_target(torch.tensor([1.0, 1.0]), torch.tensor([False, True]), torch.tensor([2.0, 2.0]), 0.5
                       ).tolist() == [2.0, 1.0]
    # linear actor a = W s and critic Q = c . a: dL/dW = -(1/n) sum_i c s_i^T
    w = torch.zeros(2, 3, requires_grad=True)
    s = torch.tensor([[1.0, 2.0, 3.0], [0.0, -1.0, 1.0]])
    c = torch.tensor([0.5, -2.0])
    dpg_loss((s @ w.T) @ c, normalizer=2.0).backward()
    expected = -(torch.outer(c, s[0]) + torch.outer(c, s[1])) / 2
    torch.testing.assert_close(w.grad, expected)


def test_polyak_update():
    target, online = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    before = [p.detach().clone() for p in target.parameters()]
    polyak(target, online, 0.1)
    for t, b, o in zip(target.parameters(), before, online.parameters()):
        torch.testing.assert_close(t, 0.9 * b + 0.1 * o)


def replay_config(**buffer):
    return from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"name": "sac"},
                                    "buffer": {"replay_capacity": 100, "replay_min": 0, **buffer},
                                    "sac": {"batch_size": 8, "updates_per_batch": 1, "replay_ratio": 1000.0}})


def replay_segment(active_steps: int, version: int, horizon=10, agents=4):
    mask = np.zeros((horizon, agents), bool)
    mask.flat[:active_steps] = True
    z = lambda *shape: np.zeros(shape, np.float32)
    agent = {"observation": z(horizon, agents, 3), "neighbours": z(horizon, agents, 1, 1), "action": z(horizon, agents, 2),
             "reward": z(horizon, agents), "done": np.zeros((horizon, agents), bool), "mask": mask}
    env = {"global_state": z(horizon, 2), "policy_version": np.full(horizon, version, np.int64)}
    tail = {"observation": z(agents, 3), "neighbours": z(agents, 1, 1), "global_state": z(2)}
    return agent, env, tail


def test_replay_samples_agent_steps_uniformly():
    store = make_store(replay_config())
    sizes = (5, 17, 30, 8)  # uneven segments: a per-segment-uniform sampler would fail this
    for v, size in enumerate(sizes):
        store.add(("a", v), *replay_segment(size, v))
    draws = 60_000
    seg, t, n = store.sample_index(draws)
    slots = seg * 1000 + t * 10 + n
    _, counts = np.unique(slots, return_counts=True)
    assert len(counts) == sum(sizes)  # every stored agent-step can be drawn, nothing else
    expected = draws / sum(sizes)
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    dof = sum(sizes) - 1
    assert chi2 < dof + 5 * math.sqrt(2 * dof), chi2


def test_replay_evicts_the_oldest_segments_beyond_capacity():
    store = make_store(replay_config())
    for v in range(3):
        store.add(("a", 0), *replay_segment(40, v))
    assert store.stored == 80 <= 100 and store.counters["agent_steps_evicted"] == 40
    assert [int(s.env["policy_version"][0]) for s in store.segments] == [1, 2]
    assert store.held() == (sum(s.sequences for s in store.segments), 80)  # what a buffer fault would lose
    agent, env, info = store.take_batch()
    assert set(env["policy_version"].tolist()) <= {1, 2} and info["mean_version_gap"] <= 0


def test_replay_rate_limiter_keeps_the_replay_ratio():
    config = replay_config(replay_min=20)
    config = from_dict(OptimaConfig, {**{"scenario": {"num_vehicles": 4}, "algo": {"name": "sac"}},
                                      "buffer": {"replay_capacity": 1000, "replay_min": 20},
                                      "sac": {"batch_size": 10, "updates_per_batch": 1, "replay_ratio": 1.0}})
    store = make_store(config)
    store.add(("a", 0), *replay_segment(15, 0))
    assert store.take_batch() is None  # below replay_min
    store.add(("a", 0), *replay_segment(15, 0))
    assert store.take_batch() is not None  # 30 collected, 10 past the minimum: one batch of 10
    assert store.take_batch() is None  # the learner is ahead of the ratio until more data comes
    store.add(("a", 0), *replay_segment(10, 0))
    assert store.take_batch() is not None


def ctce_spec():
    return PolicySpec(observation_size=3, neighbour_size=2, global_size=4, hidden=(8, 8), policy="ctce")


def rows(obs, active, envs=2):
    m = obs.shape[0]
    return Rows(torch.as_tensor(obs), torch.zeros(m, 1, 2), torch.arange(envs).repeat_interleave(m // envs),
                torch.as_tensor(active), torch.zeros(envs, 4))


def test_ctce_is_permutation_equivariant_within_an_environment():
    torch.manual_seed(0)
    body = ActorBody(ctce_spec(), 2, last_gain=1.0)
    obs = torch.randn(10, 3)
    active = torch.ones(10, dtype=torch.bool)
    out = body(rows(obs, active))
    perm = torch.tensor([3, 0, 4, 1, 2, 5, 6, 7, 8, 9])  # vehicles of environment 0 reordered
    torch.testing.assert_close(body(rows(obs[perm], active)), out[perm])


def test_ctce_pool_ignores_inactive_vehicles_and_sees_active_ones():
    torch.manual_seed(0)
    body = ActorBody(ctce_spec(), 2, last_gain=1.0)
    obs = torch.randn(10, 3)
    active = torch.ones(10, dtype=torch.bool)
    active[4] = False
    out = body(rows(obs, active))
    changed = obs.clone()
    changed[4] += 5.0  # an inactive vehicle of environment 0
    new = body(rows(changed, active))
    torch.testing.assert_close(new[:4], out[:4])
    changed = obs.clone()
    changed[1] += 5.0  # an active one: its neighbours in environment 0 see it through the pool, env 1 does not
    new = body(rows(changed, active))
    assert not torch.allclose(new[0], out[0]) and torch.allclose(new[5:], out[5:])


def request_of(res, active=None):
    """An actor's request for one step, as the inference replica decodes it."""
    dims = Dims.of(from_dict(OptimaConfig, {"scenario": {"num_vehicles": res.active.shape[1]}}).scenario)
    res = res if active is None else dataclasses.replace(res, active=active)
    return parse_request(observation_request(Sender("actor", "r").header(), res, 1 << 24), dims, 1 << 24, "r").arrays


def test_inference_batching_never_splits_or_mixes_environments():
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 6}, "algo": {"policy": "ctce", "hidden": [16, 16]}})

    torch.manual_seed(0)
    policy = make_policy(config).eval()
    requests = []
    for e, seed in ((2, 1), (3, 2), (1, 3)):  # three actors' requests of different sizes
        res = IntersectionVecEnv(config.scenario, num_envs=e).reset(seed=seed)
        active = res.active.copy()
        active[0, 0] = False  # a slot out of the scene is not sent
        requests.append(request_of(res, active))
    together, layouts, _ = batch_rows(requests, "cpu")
    assert [a.shape for a in layouts] == [(2, 6), (3, 6), (1, 6)]
    assert len(together) == sum(int(a.sum()) for a in layouts) == 6 * 6 - 3
    assert together.env_row.tolist() == sorted(together.env_row.tolist())  # environment by environment
    assert len(set(together.env_row.tolist())) == 6 == len(together.global_state)  # one row per environment
    joint = policy.act(together, deterministic=True)["action"]
    start = 0
    for request in requests:
        alone = policy.act(batch_rows([request], "cpu")[0], deterministic=True)["action"]
        torch.testing.assert_close(joint[start:start + len(alone)], alone)  # its neighbours do not matter
        start += len(alone)


def policy_and_scene_with_empty_slots(algo: str, kind: str):
    """A small policy of the algorithm and kind, and a scene of 3 environments x 6 slots, some of them not
    acting (two of the first environment's, one of the last's)."""
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 6},
                                      "algo": {"name": algo, "policy": kind, "hidden": [16, 16]}})
    torch.manual_seed(0)
    policy = make_policy(config).eval()
    res = IntersectionVecEnv(config.scenario, num_envs=3).reset(seed=4)
    active = res.active.copy()
    active[0, :2] = active[2, 5] = False
    return config, policy, res, active


@pytest.mark.parametrize("algo", REGISTERED)
@pytest.mark.parametrize("kind", ["ctde", "ctce"])
def test_a_request_of_the_active_slots_gives_the_full_pass_outputs(algo, kind):
    """The wire carries active vehicles only and inference computes only them: every active slot's outputs in
    the reply are those of a pass over all slots, the others are zero."""
    config, policy, res, active = policy_and_scene_with_empty_slots(algo, kind)
    every_slot = rows_from_arrays(res.observation, res.neighbours, res.global_state, active)
    full = {k: v.numpy().reshape(3, 6, *v.shape[1:]) for k, v in policy.act(every_slot, deterministic=True).items()}
    rows, layouts, _ = batch_rows([request_of(res, active)], "cpu")
    passed = {k: v.float().numpy() for k, v in policy.act(rows, deterministic=True).items()}
    (payload,) = replies(Sender("inference", config.run.name), 0, passed, layouts, 1 << 24)
    reply = parse_reply(config, payload, expected_outputs(res, policy_outputs(config)), VersionGate(10, "reply"))
    assert reply["outputs"].keys() == full.keys()
    for name, value in reply["outputs"].items():
        np.testing.assert_allclose(value[active], full[name][active], rtol=1e-6, atol=1e-6)
        assert (value[~active] == 0).all()


@pytest.mark.parametrize("algo", REGISTERED)
@pytest.mark.parametrize("kind", ["ctde", "ctce"])
def test_acting_on_active_rows_only_gives_the_full_pass_outputs(algo, kind):
    """In-process acting (evaluation, the synchronous loop) skips inactive slots: every active row's outputs are
    the full pass's, the others are zero."""
    _, policy, res, active = policy_and_scene_with_empty_slots(algo, kind)
    rows = rows_from_arrays(res.observation, res.neighbours, res.global_state, active)
    full, skipped = policy.act(rows, deterministic=True), act_active(policy, rows, deterministic=True)
    assert full.keys() == skipped.keys()
    on = rows.active
    assert on.sum() == active.sum() and not on.all()
    for name in full:
        torch.testing.assert_close(skipped[name][on], full[name][on])
        assert (skipped[name][~on] == 0).all()
    none = act_active(policy, dataclasses.replace(rows, active=torch.zeros_like(on)), deterministic=True)
    assert all((v == 0).all() and v.shape == full[k].shape for k, v in none.items())


@pytest.mark.parametrize("algo", REGISTERED)
def test_each_algorithm_updates_on_its_batch_schema(algo):
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"name": algo, "hidden": [16, 16]},
                                      **{name: {"batch_size": 16, "updates_per_batch": 2}
                                         for name, a in ALGORITHMS.items() if not a.on_policy}})
    learner = make_learner(config, "cpu")
    before = [p.detach().clone() for p in learner.policy.parameters()]
    stats = learner.update(batch_from_arrays(*synthetic_batch(config, 32), "cpu"))
    assert stats and all(math.isfinite(v) for v in stats.values())
    assert any(not torch.equal(a, b) for a, b in zip(before, learner.policy.parameters()))


def test_td3_bootstraps_from_the_smaller_twin_and_delays_the_actor_and_targets():
    reward, done = torch.tensor([1.0, 0.5]), torch.tensor([False, True])
    next_q = smallest((torch.tensor([2.0, 3.0]), torch.tensor([1.0, 4.0])))
    assert torch.equal(next_q, torch.tensor([1.0, 3.0])) and torch.equal(smallest((next_q,)), next_q)
    target = ddpg_target(reward, done, next_q, 0.9)
    assert torch.allclose(target, torch.tensor([1.0 + 0.9 * 1.0, 0.5]))  # min(2, 1); a done step: r alone
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"name": "td3", "hidden": [16, 16]},
                                      "td3": {"batch_size": 16, "updates_per_batch": 1, "policy_delay": 2}})
    learner = make_learner(config, "cpu")
    batch = batch_from_arrays(*synthetic_batch(config, 32), "cpu")

    def moved(module, before) -> bool:
        return any(not torch.equal(a, b) for a, b in zip(before, module.parameters()))

    watched = (learner.actor, learner.critic, learner.actor_target, learner.critic_target)
    for step, actor_step in enumerate((True, False, True)):
        before = [[p.detach().clone() for p in m.parameters()] for m in watched]
        learner.update(batch)
        actor, critic, actor_target, critic_target = (moved(m, b) for m, b in zip(watched, before))
        assert critic and (actor, actor_target, critic_target) == (actor_step,) * 3, step


def test_a_bf16_update_follows_the_fp32_one_and_keeps_fp32_state():
    """learner.precision=bf16: the same minibatch's losses and gradients as fp32 within bf16's precision, the
    weights and Adam's moments stay fp32, and the update moves the parameters the same way."""
    base = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [64, 64]},
                                    "ppo": {"epochs": 1, "minibatches": 1, "target_kl": 0.0}})
    batch = batch_from_arrays(*synthetic_batch(base, 256), "cpu")
    learners, grads, parts = {}, {}, {}
    for precision in ("fp32", "bf16"):
        config = dataclasses.replace(base, learner=dataclasses.replace(base.learner, precision=precision))
        torch.manual_seed(0)
        learners[precision] = make_learner(config, "cpu")
        parts[precision] = learners[precision].compute_gradients(batch)
        grads[precision] = torch.cat([p.grad.flatten() for p in learners[precision].policy.parameters()])
    cosine = torch.nn.functional.cosine_similarity(grads["fp32"], grads["bf16"], dim=0)
    assert cosine > 0.99, cosine
    for key in ("policy_loss", "value_loss", "entropy"):
        assert parts["bf16"][key] == pytest.approx(parts["fp32"][key], rel=0.03, abs=1e-3), key
    low = learners["bf16"]
    before = [p.detach().clone() for p in low.policy.parameters()]
    low.update(batch)
    assert all(p.dtype == torch.float32 for p in low.policy.parameters())
    assert all(v.dtype == torch.float32 for s in low.optimizer.state.values() for v in s.values()
               if torch.is_tensor(v) and v.is_floating_point())
    assert any(not torch.equal(a, b) for a, b in zip(before, low.policy.parameters()))


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_the_fp32_tanh_gives_nn_tanhs_values_and_gradients(dtype):
    """nets.Tanh evaluates in fp32 for speed; in either dtype its outputs and input gradients are nn.Tanh's to
    within fp32 rounding (bf16: one rounding step), alone and under autocast."""
    torch.manual_seed(3)
    x = (4 * torch.randn(512, 64)).to(dtype)
    grad = torch.randn(512, 64).to(dtype)
    out = {}
    for name, module in (("reference", torch.nn.Tanh()), ("ours", Tanh())):
        xx = x.clone().requires_grad_()
        y = module(xx)
        y.backward(grad)
        out[name] = (y.detach(), xx.grad)
    assert out["ours"][0].dtype == dtype
    # fp32: values within 2e-7 (tanh as 2 sigmoid(2x) - 1), so 1 - y^2 within 4e-7 times the upstream gradient;
    # bf16: the same value or the next one (8 bits of mantissa)
    tolerance = 2e-7 if dtype == torch.float32 else 2.0 ** -7
    (y, dx), (y_ref, dx_ref) = out["ours"], out["reference"]
    assert float((y.float() - y_ref.float()).abs().max()) <= tolerance
    assert bool(((dx.float() - dx_ref.float()).abs() <= 2 * tolerance * grad.float().abs() + 1e-12).all())
    layer = torch.nn.Linear(64, 64)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        a, b = torch.nn.Tanh()(layer(x.float())), Tanh()(layer(x.float()))
    assert a.dtype == b.dtype == torch.bfloat16 and float((a.float() - b.float()).abs().max().detach()) <= 2.0 ** -7


def test_auto_precision_is_bf16_for_ppo_where_the_cpu_has_bf16_units():
    cpu = torch.device("cpu")
    assert resolve_precision("fp32", cpu) == "fp32" and resolve_precision("bf16", cpu) == "bf16"
    assert resolve_precision("auto", cpu) == ("bf16" if cpu_has_bf16_units() else "fp32")
    assert [name for name, a in ALGORITHMS.items() if a.bf16] == ["ppo"]  # the others' updates run fp32
    flags = open("/proc/cpuinfo").read()
    assert cpu_has_bf16_units() == (" amx_bf16" in flags or " avx512_bf16" in flags)
    default = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [8]}})
    assert default.learner.precision == "auto"
    assert make_learner(default, "cpu").precision == resolve_precision("auto", cpu)
    fp32 = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [8]},
                                    "learner": {"precision": "fp32"}})
    assert make_learner(fp32, "cpu").precision == "fp32"


def test_a_bf16_inference_pass_answers_what_the_fp32_one_does():
    """inference.precision=bf16: the same request's actions (the same noise drawn) and log-probabilities
    as the fp32 pass within bf16's rounding, every output fp32; fp32 by default, auto the learner's rule for PPO
    and fp32 for an algorithm without bf16, which refuses an explicit bf16 naming the key."""
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 8}})
    env = IntersectionVecEnv(config.scenario, num_envs=3)
    res = env.reset(seed=5)
    for _ in range(40):  # vehicles near one another: the neighbours' and global state's parts not all zero
        res = env.step(np.tile([0.0, 0.5], (*res.active.shape, 1)))
    payload = observation_request(Sender("actor", "r").header(), res, 1 << 24)
    rows, _, who = batch_rows([parse_request(payload, Dims.of(config.scenario), 1 << 24, "r").arrays], "cpu")
    torch.manual_seed(0)
    policy = make_policy(config).eval()
    with torch.no_grad():  # a mean that moves with the input, as a trained policy's does
        policy.actor.head[-1].weight.mul_(100.0)
    out = {}
    for precision in ("fp32", "bf16"):
        torch.manual_seed(1)
        with matmul_precision(precision, torch.device("cpu")):
            out[precision] = forward([policy], rows, who)
    assert out["fp32"].keys() == out["bf16"].keys() and len(who) > 8
    for name, value in out["bf16"].items():
        reference = out["fp32"][name]
        assert value.dtype == np.float32 and value.shape == reference.shape, name
        scale = float(np.abs(reference).max())
        assert float(np.abs(value - reference).max()) <= 0.03 * scale + 1e-3, name
    # the pass did run in bf16 (the log-probability of a drawn action depends on its noise alone)
    assert not np.array_equal(out["bf16"]["action"], out["fp32"]["action"])
    cpu = torch.device("cpu")
    assert serving_precision(config, cpu) == "fp32"
    auto = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 8}, "inference": {"precision": "auto"}})
    assert serving_precision(auto, cpu) == resolve_precision("auto", cpu)
    sac = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"name": "sac"},
                                   "inference": {"precision": "auto"}})
    assert serving_precision(sac, cpu) == "fp32"
    with pytest.raises(ConfigError, match="inference.precision bf16 is implemented for ppo only"):
        from_dict(OptimaConfig, {"algo": {"name": "sac"}, "inference": {"precision": "bf16"}})


@pytest.mark.parametrize("policy_kind", ["ctde", "ctce"])
def test_a_bf16_pass_on_padded_rows_answers_what_the_unpadded_pass_does(policy_kind):
    """Under bf16 autocast act_rows runs a multiple of BF16_ROWS rows; the zero rows it appends join no CTCE pool
    and their outputs are dropped, so each row's outputs are the unpadded pass's (to bf16's rounding)."""
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 8}, "algo": {"policy": policy_kind}})
    env = IntersectionVecEnv(config.scenario, num_envs=3)
    res = env.reset(seed=2)
    for _ in range(30):
        res = env.step(np.tile([0.0, 0.5], (*res.active.shape, 1)))
    rows = rows_from_arrays(res.observation, res.neighbours, res.global_state, res.active)
    rows = rows.select(rows.active.nonzero().squeeze(-1))
    assert len(rows) % BF16_ROWS, len(rows)  # padding happens
    torch.manual_seed(0)
    policy = make_policy(config).eval()
    with torch.no_grad():
        policy.actor.head[-1].weight.mul_(100.0)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        padded, plain = act_rows(policy, rows, deterministic=True), policy.act(rows, deterministic=True)
    for name in plain:
        assert padded[name].shape == plain[name].shape, name
        scale = float(plain[name].abs().max())
        assert float((padded[name] - plain[name]).abs().max()) <= 0.01 * scale + 1e-4, name


def test_freed_memory_is_kept_for_reuse():
    """The services' allocator setting (glibc's mallopt) takes: without it a bf16 update page-faults on every
    fresh activation."""
    assert keep_freed_memory()


@pytest.mark.parametrize("with_action", [False, True])
def test_the_factored_critic_equals_its_concatenated_reference(with_action):
    """The global state's share of the first layer, computed once per environment row, is the same function as
    the one Linear over each row's concatenated input (values and gradients)."""
    torch.manual_seed(1)
    spec = PolicySpec(observation_size=9, neighbour_size=12, global_size=20, hidden=(32, 32))
    critic = Critic(spec, with_action=with_action).double()
    m, r = 50, 7
    rows = Rows(observation=torch.randn(m, 9, dtype=torch.float64), neighbours=torch.randn(m, 3, 4, dtype=torch.float64),
                env_row=torch.randint(0, r, (m,)), active=torch.ones(m, dtype=torch.bool),
                global_state=torch.randn(r, 20, dtype=torch.float64))
    action = torch.randn(m, 2, dtype=torch.float64) if with_action else None
    fast, slow = critic(rows, action), critic.reference(rows, action)
    torch.testing.assert_close(fast.double(), slow.double(), rtol=1e-6, atol=1e-6)
    grads = []
    for out in (fast, slow):
        critic.zero_grad()
        out.square().sum().backward()
        grads.append(torch.cat([p.grad.flatten() for p in critic.parameters()]))
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-6, atol=1e-6)


def test_a_batch_from_read_only_arrays_owns_its_memory_and_warns_nothing():
    """Decoded batches view a message's read-only bytes: the tensors must be copies, not views torch warns about."""
    data = np.frombuffer(np.arange(6, dtype=np.float32).tobytes(), dtype=np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        batch = batch_from_arrays({"x": data}, {"g": data.reshape(2, 3)}, "cpu")
    batch.agent["x"][0] = 9.0
    batch.env["g"][1, 2] = 7.0
    assert data[0] == 0.0 and data[5] == 5.0


def test_gradients_are_clipped_jointly_or_per_network():
    """ppo.clip_per_network: the actor's step no longer shrinks with the critic's gradient."""
    def params(actor_grad: float, critic_grad: float):
        actor, critic = torch.nn.Parameter(torch.zeros(4)), torch.nn.Parameter(torch.zeros(4))
        actor.grad, critic.grad = torch.full((4,), actor_grad / 2), torch.full((4,), critic_grad / 2)
        return actor, critic  # grad norms: actor_grad, critic_grad

    actor, critic = params(3.0, 400.0)
    norm = clip_and_step(torch.optim.SGD([actor, critic], lr=1.0), [[actor, critic]], 0.5)
    assert norm == pytest.approx(np.hypot(3.0, 400.0))
    assert float(actor.norm()) == pytest.approx(3.0 * 0.5 / np.hypot(3.0, 400.0), rel=1e-4)  # starved
    actor, critic = params(3.0, 400.0)
    clip_and_step(torch.optim.SGD([actor, critic], lr=1.0), [[actor], [critic]], 0.5)
    assert float(actor.norm()) == pytest.approx(0.5, rel=1e-4) and float(critic.norm()) == pytest.approx(0.5, rel=1e-4)

    for per_network in (False, True):
        config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [8, 8]},
                                          "ppo": {"clip_per_network": per_network}})
        learner = make_learner(config, "cpu")
        groups = learner.clip_groups
        assert len(groups) == (2 if per_network else 1)
        flat = [p for group in groups for p in group]
        assert len(flat) == len(list(learner.policy.parameters()))
        assert {id(p) for p in flat} == {id(p) for p in learner.policy.parameters()}
        if per_network:
            assert any(p is learner.policy.log_std for p in groups[0])
            assert {id(p) for p in groups[1]} == {id(p) for p in learner.policy.critic.parameters()}


def test_the_kl_adaptive_step_shrinks_over_twice_the_target_grows_under_half_and_stays_in_range():
    assert adapted_lr_factor(1.0, 0.05, 0.01) == pytest.approx(1 / LR_FACTOR_STEP)
    assert adapted_lr_factor(1.0, 0.001, 0.01) == pytest.approx(LR_FACTOR_STEP)
    assert adapted_lr_factor(2.0, 0.01, 0.01) == 2.0 and adapted_lr_factor(2.0, math.nan, 0.01) == 2.0
    low, high = 1.0, 1.0
    for _ in range(50):
        low, high = adapted_lr_factor(low, 1.0, 0.01), adapted_lr_factor(high, 0.0, 0.01)
    assert (low, high) == LR_FACTOR_RANGE


def test_the_kl_adaptive_rate_scales_the_schedule_and_travels_with_a_checkpoint(tmp_path):
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [16, 16]},
                                      "ppo": {"lr_kl_target": 100.0}})  # every KL is under half of it
    learner = make_learner(config, "cpu")
    batch = batch_from_arrays(*synthetic_batch(config, 32), "cpu")
    first = learner.update(batch, progress=0.5)
    assert first["lr"] == pytest.approx(config.ppo.lr * 0.5)  # the schedule's rate, the factor still 1
    second = learner.update(batch, progress=0.5)
    assert second["lr"] == pytest.approx(config.ppo.lr * 0.5 * 1.5)
    save_checkpoint(tmp_path, learner.modules, learner.optimizers, 2, {"algo": "ppo"})
    fresh = make_learner(config, "cpu")
    restore(latest_checkpoint(tmp_path), fresh.modules, fresh.optimizers, "cpu")
    assert fresh.update(batch, progress=0.5)["lr"] == pytest.approx(config.ppo.lr * 0.5 * 1.5 ** 2)
    off = make_learner(from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [16, 16]}}),
                       "cpu")
    assert [off.update(batch, progress=0.5)["lr"] for _ in range(2)] == [pytest.approx(config.ppo.lr * 0.5)] * 2
    restore(latest_checkpoint(tmp_path), off.modules, off.optimizers, "cpu")  # the adaptive run's factor, now off
    assert off.update(batch, progress=0.5)["lr"] == pytest.approx(config.ppo.lr * 0.5)


def test_ppo_reports_how_well_each_critic_head_predicted_its_returns():
    returns = torch.tensor([1.0, 2.0, 3.0, 4.0])
    assert explained_variance(returns, returns) == 1.0
    assert explained_variance(returns, torch.zeros(4)) == pytest.approx(0.0)
    assert explained_variance(returns, returns.flip(0)) == pytest.approx(1 - 4.0)  # var(r - flip) / var(r) = 4
    assert math.isnan(explained_variance(torch.ones(4), returns))
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [16, 16]}})
    batch = batch_from_arrays(*synthetic_batch(config, 32), "cpu")
    stats = make_learner(config, "cpu").update(batch)
    assert stats["cost_explained_variance"] == pytest.approx(
        explained_variance(batch.agent["cost_returns"], batch.agent["cost_value"]), nan_ok=True)
    assert stats["explained_variance"] != stats["cost_explained_variance"]


def test_a_separate_cost_critic_owns_the_cost_value_and_is_clipped_with_the_critic():
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [16, 16]},
                                      "ppo": {"cost_critic": "separate", "clip_per_network": True}})
    learner = make_learner(config, "cpu")
    policy = learner.policy
    batch = batch_from_arrays(*synthetic_batch(config, 32), "cpu")
    rows = batch.rows()
    value, cost_value, _ = policy.values(rows)
    with torch.no_grad():
        for p in policy.cost_critic.parameters():
            p.add_(0.5)
    moved_value, moved_cost, _ = policy.values(rows)
    torch.testing.assert_close(moved_value, value)  # the reward's value does not read the cost critic
    assert not torch.allclose(moved_cost, cost_value)
    cost_ids = {id(p) for p in policy.cost_critic.parameters()}
    assert cost_ids <= {id(p) for p in learner.clip_groups[1]} and not cost_ids & {id(p) for p in
                                                                                  learner.clip_groups[0]}
    before = [p.detach().clone() for p in policy.cost_critic.parameters()]
    stats = learner.update(batch)
    assert math.isfinite(stats["cost_value_loss"])
    assert all(not torch.equal(a, b) for a, b in zip(before, policy.cost_critic.parameters()))
    shared = make_learner(from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [16, 16]}}),
                          "cpu").policy
    assert shared.cost_critic is None and shared.critic.outputs == 2
