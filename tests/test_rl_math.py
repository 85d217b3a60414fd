"""The learning math against slow references and hand-computed values."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.numpy import load_file

from optima.algos.ppo.config import PPOConfig
from optima.algos.ppo.learner import ppo_loss
from optima.algos.ppo.policy import PPOPolicy
from optima.algos.ppo.store import is_stale, version_gap
from optima.rl.checkpoint import read_meta, restore, save_checkpoint
from optima.rl.gae import gae, gae_reference, running_sums, running_sums_reference
from optima.rl.nets import PolicySpec, rows_from_arrays
from optima.rl.normalize import RewardScaler, RunningMeanStd
from optima.weights import load_weights, weights_to_bytes
from optima.wire.codec import WireError

HERE = Path(__file__).resolve().parent


def test_gae_matches_slow_reference_with_dones_and_masks(rng):
    steps, agents = 40, 12
    reward = rng.normal(size=(steps, agents))
    value = rng.normal(size=(steps, agents))
    done = rng.random((steps, agents)) < 0.08
    mask = np.ones((steps, agents), bool)
    for i in range(agents):  # after a done the slot idles for a while, then a new episode starts
        for t in np.flatnonzero(done[:, i]):
            mask[t + 1:t + 1 + rng.integers(0, 5), i] = False
    done &= mask
    bootstrap = rng.normal(size=agents)
    adv, ret = gae(reward, value, done, mask, bootstrap, 0.99, 0.95)
    ref_adv, ref_ret = gae_reference(reward, value, done, mask, bootstrap, 0.99, 0.95)
    np.testing.assert_allclose(adv, ref_adv, atol=1e-4)
    np.testing.assert_allclose(ret, ref_ret, atol=1e-4)
    assert (adv[~mask] == 0).all()


@pytest.mark.parametrize("gamma", [1.0, 0.99])
def test_running_sums_match_the_numpy_loop(rng, gamma):
    steps, agents = 50, 9
    x = rng.normal(size=(steps, agents))
    mask = rng.random((steps, agents)) < 0.7
    reset = rng.random((steps, agents)) < 0.1
    start = rng.normal(size=agents)
    out, end = running_sums(x, mask, reset, start, gamma)
    ref_out, ref_end = running_sums_reference(x, mask, reset, start, gamma)
    np.testing.assert_allclose(out, ref_out, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(end, ref_end, rtol=1e-12, atol=1e-12)
    assert (out[~mask] == 0).all() and start.tolist() != end.tolist()


def test_gae_by_hand():
    # two steps, gamma 0.5, lambda 1: delta1 = 1 + 0.5*4 - 2 = 1 (bootstrap 4); delta0 = 0 + 0.5*2 - 1 = 0
    adv, ret = gae(np.array([[0.0], [1.0]]), np.array([[1.0], [2.0]]), np.zeros((2, 1), bool),
                   np.ones((2, 1), bool), np.array([4.0]), gamma=0.5, lam=1.0)
    np.testing.assert_allclose(adv[:, 0], [0.0 + 0.5 * 1.0, 1.0])
    np.testing.assert_allclose(ret[:, 0], [1.5, 3.0])


def test_ppo_loss_by_hand():
    cfg = PPOConfig(clip=0.2, value_clip=0.5, vf_coef=0.5, ent_coef=0.01)
    new_lp, old_lp = torch.tensor([0.0, np.log(2.0)]), torch.tensor([0.0, 0.0])
    adv = torch.tensor([1.0, 1.0])
    new_v, old_v, ret = torch.tensor([1.0, 3.0]), torch.tensor([0.0, 0.0]), torch.tensor([2.0, 3.0])
    entropy = torch.tensor([1.0, 3.0])
    total, parts = ppo_loss(new_lp, entropy, new_v, old_lp, old_v, adv, ret, cfg, normalizer=2.0)
    # ratios 1 and 2; clipped surrogate: -(1*1) and -(1*1.2) -> policy loss mean -1.1
    assert float(parts["policy_loss"]) == pytest.approx(-1.1)
    # values: sample 0: unclipped (1-2)^2 = 1, clipped 0.5 -> (0.5-2)^2 = 2.25 -> max 2.25
    #         sample 1: unclipped 0, clipped (0.5-3)^2 = 6.25 -> 6.25; loss 0.5 * mean = 2.125
    assert float(parts["value_loss"]) == pytest.approx(2.125)
    assert float(parts["entropy"]) == pytest.approx(2.0)
    assert float(total) == pytest.approx(-1.1 - 0.01 * 2.0 + 0.5 * 2.125)


def test_running_mean_std_matches_numpy(rng):
    stats = RunningMeanStd(epsilon=0.0)
    chunks = [rng.normal(3, 2, size=n) for n in (5, 100, 1, 37)]
    for c in chunks:
        stats.update(c)
    allx = np.concatenate(chunks)
    assert stats.mean == pytest.approx(allx.mean()) and stats.var == pytest.approx(allx.var())


def test_reward_scaler_divides_by_std_of_discounted_returns():
    scaler = RewardScaler(gamma=0.5)
    reward = np.ones((3, 1))
    out = scaler.scale(("a", 0), reward, np.zeros((3, 1), bool), np.ones((3, 1), bool))
    returns = np.array([1.0, 1.5, 1.75])  # running discounted return of the stream at each step
    # the running statistics' prior (count 1e-4) is negligible: the scale is the std of these returns
    np.testing.assert_allclose(out[:, 0], 1.0 / returns.std(), rtol=1e-3)
    again = scaler.scale(("a", 0), reward, np.zeros((3, 1), bool), np.ones((3, 1), bool))
    assert again[0, 0] != out[0, 0]  # the stream's return carries over to its next segment


def test_staleness_rule_on_scripted_versions():
    assert version_gap(10, np.array([2, 2, 3, 3])) == 7.5
    assert not is_stale(10, np.array([2, 2, 3, 3]), 8.0)
    assert is_stale(11, np.array([2, 2, 3, 3]), 8.0)


def tiny_spec(**kw):
    return PolicySpec(**{"observation_size": 5, "neighbour_size": 4, "global_size": 6, "hidden": (8,), **kw})


def test_weights_round_trip_and_mismatch_errors():
    a, b = PPOPolicy(tiny_spec()), PPOPolicy(tiny_spec())
    load_weights(b, weights_to_bytes(a))
    for pa, pb in zip(a.parameters(), b.parameters()):
        assert torch.equal(pa, pb)
    other = PPOPolicy(tiny_spec(observation_size=6))
    with pytest.raises(WireError, match="the model expects"):
        load_weights(other, weights_to_bytes(a))
    with pytest.raises(WireError, match="not safetensors"):
        load_weights(other, b"not safetensors")


def test_checkpoint_round_trip_restores_model_optimizer_and_version(tmp_path):
    model = PPOPolicy(tiny_spec())
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    rows = rows_from_arrays(np.ones((1, 1, 5)), np.ones((1, 1, 2, 2)), np.ones((1, 6)), np.ones((1, 1), bool))
    model.critic(rows).sum().backward()
    opt.step()
    path = save_checkpoint(tmp_path, {"policy": model}, {"policy": opt}, 7, {"note": "x"})
    assert not any(p.suffix in (".pt", ".pkl") for p in path.iterdir())
    loaded = PPOPolicy(tiny_spec())
    opt2 = torch.optim.Adam(loaded.parameters(), lr=1e-3)
    meta = restore(tmp_path, {"policy": loaded}, {"policy": opt2})
    assert meta["version"] == 7 and read_meta(tmp_path)["note"] == "x"
    for pa, pb in zip(model.parameters(), loaded.parameters()):
        assert torch.equal(pa, pb)
    s1, s2 = opt.state_dict()["state"], opt2.state_dict()["state"]
    assert s1.keys() == s2.keys()
    for k in s1:
        assert torch.equal(s1[k]["exp_avg"], s2[k]["exp_avg"]) and float(s1[k]["step"]) == float(s2[k]["step"])


def test_a_captured_state_is_a_copy_and_resume_checkpoints_keep_only_the_newest(tmp_path):
    """What the learner's writer saves is the state at capture (training goes on meanwhile); a resume checkpoint
    replaces the previous one, history checkpoints stay, `latest` names the newest of either."""
    from optima.rl.checkpoint import capture, latest_checkpoint, write_checkpoint

    model = PPOPolicy(tiny_spec())
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    state = capture({"policy": model}, {"policy": opt})
    before = [p.detach().clone() for p in model.parameters()]
    with torch.no_grad():
        for p in model.parameters():
            p.add_(1.0)  # an update after the capture
    write_checkpoint(tmp_path, state, 1, {}, "resume")
    write_checkpoint(tmp_path, state, 2, {})
    write_checkpoint(tmp_path, state, 3, {}, "resume")
    assert latest_checkpoint(tmp_path).name == "resume-0000003"
    write_checkpoint(tmp_path, state, 4, {}, "resume")
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == ["resume-0000004", "update-0000002"]
    loaded = PPOPolicy(tiny_spec())
    assert restore(tmp_path, {"policy": loaded}, {"policy": torch.optim.Adam(loaded.parameters())})["version"] == 4
    assert all(torch.equal(a, b) for a, b in zip(before, loaded.parameters()))


def test_a_run_starts_from_another_runs_networks_with_fresh_optimizers(tmp_path):
    """learner.init_from: the networks of the source checkpoint, Adam's state empty, the constraint multiplier
    this run's own; a source whose shapes do not fit the config is refused in one line naming the key."""
    from optima.algos import make_learner
    from optima.config import OptimaConfig, from_dict
    from optima.services.learner.start import start_from

    def learner(hidden, seed):
        torch.manual_seed(seed)
        return make_learner(from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4},
                                                     "algo": {"hidden": hidden}}), "cpu")

    source = learner([16, 16], 0)
    for p in source.policy.parameters():
        p.grad = torch.ones_like(p)
    source.optimizers["policy"].step()  # the source has optimizer state; the new run must not take it
    source.modules["constraint"].smoothed.fill_(0.5)  # nor the source's multiplier state
    save_checkpoint(tmp_path / "src" / "checkpoints", source.modules, source.optimizers, 9, {})
    fresh = learner([16, 16], 1)
    start_from(fresh, str(tmp_path / "src"), "cpu")
    for a, b in zip(source.policy.state_dict().values(), fresh.policy.state_dict().values()):
        assert torch.equal(a, b)
    assert fresh.modules["constraint"].smoothed.isnan()  # not loaded: no parameters, this run's state
    assert all(not opt.state for opt in fresh.optimizers.values())
    with pytest.raises(SystemExit, match="learner.init_from"):
        start_from(learner([32, 32], 0), str(tmp_path / "src"), "cpu")


@pytest.mark.parametrize("algo,policy,precision", [("ppo", "ctde", "fp32"), ("ppo", "ctce", "fp32"),
                                                    ("sac", "ctde", "fp32"), ("ddpg", "ctde", "fp32"),
                                                    ("td3", "ctde", "fp32"),
                                                    ("ppo", "ctde", "bf16")])
def test_two_learners_sum_to_one_learner_gradient(tmp_path, algo, policy, precision):
    """Two gloo processes on the two halves of a batch produce the one-process full-batch gradient: to fp32
    rounding in fp32; in bf16 (whose products round each half differently) to within bf16's precision."""
    script = HERE / "helpers" / "grad_rank.py"
    port = str(__import__("optima.app.launcher", fromlist=["free_port"]).free_port())
    args = [str(tmp_path), algo, policy, precision]
    procs = [subprocess.Popen([sys.executable, str(script), str(rank), "2", port, *args]) for rank in range(2)]
    assert all(p.wait(timeout=120) == 0 for p in procs)
    single = subprocess.run([sys.executable, str(script), "0", "1", port, *args], timeout=120)
    assert single.returncode == 0
    g_single = load_file(tmp_path / "grad-world1-rank0.safetensors")
    for rank in range(2):
        g = load_file(tmp_path / f"grad-world2-rank{rank}.safetensors")
        for name in g_single:
            if precision == "fp32":
                np.testing.assert_allclose(g[name], g_single[name], rtol=1e-5, atol=1e-7, err_msg=name)
            else:
                error = np.linalg.norm(g[name] - g_single[name]) / max(np.linalg.norm(g_single[name]), 1e-12)
                assert error < 0.03, (name, error)
    parts = json.loads((tmp_path / "parts-world2-rank0.json").read_text())
    assert g_single and parts["policy_loss"] == pytest.approx(
        json.loads((tmp_path / "parts-world1-rank0.json").read_text())["policy_loss"],
        rel=1e-5 if precision == "fp32" else 0.02)


def test_fused_adam_steps_as_the_per_tensor_adam():
    """The learners' optimizer (torch's fused Adam kernel) against the per-tensor implementation, on the same
    gradients of the PPO policy for 30 steps: the same parameters within float rounding."""
    from optima.algos.common import adam

    spec = PolicySpec(observation_size=5, neighbour_size=6, global_size=8, hidden=(16, 16))
    torch.manual_seed(0)
    fused, plain = PPOPolicy(spec), PPOPolicy(spec)
    plain.load_state_dict(fused.state_dict())
    start = [p.detach().clone() for p in fused.parameters()]
    optimizers = adam(fused.parameters(), 3e-4, eps=1e-5), torch.optim.Adam(plain.parameters(), lr=3e-4, eps=1e-5,
                                                                           foreach=False)
    assert optimizers[0].defaults["fused"] and not optimizers[1].defaults["fused"]
    generator = torch.Generator().manual_seed(1)
    for _ in range(30):
        for a, b in zip(fused.parameters(), plain.parameters()):
            a.grad = torch.randn(a.shape, generator=generator)
            b.grad = a.grad.clone()
        for optimizer in optimizers:
            optimizer.step()
    for a, b in zip(fused.parameters(), plain.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    assert all(not torch.equal(a, b) for a, b in zip(fused.parameters(), start))  # every tensor moved
