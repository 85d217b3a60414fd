"""Human drivers in the scene: drawn at reset, never agents, and driving as the IDM model does (stopping in a
queue, yielding at the box, following every kind of route)."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from optima.algos import make_learner
from optima.algos.schema import Dims, step_values
from optima.config import OptimaConfig, dump_config, from_dict
from optima.policies import load_policy
from optima.rl.checkpoint import save_checkpoint
from optima.rl.nets import rows_from_arrays
from optima.sim.core import IntersectionVecEnv
from optima.sim.drivers import HUMAN, POLICY
from optima.sim.geometry import TURN_NAMES
from optima.sim.obs import NEIGHBOUR_FEATURES
from optima.sim.recording import McapRecorder, read_frames
from optima.sim.render import COLOURS, GROUP_COLOURS, _to_px, draw_frame, gif_from_mcap, scene_of
from optima.wire.codec import Sender, WireError
from services.actor.main import learning_only, observation_request
from services.inference.main import batch_rows, forward, parse_request
from tests.conftest import route_id


def on_route(env, route, s):
    """(x, y, heading) at route coordinate s on its entry lane."""
    lane = env.geo.routes.lanes[route][0]
    x, y = lane.position(s, 0.0)
    return x, y, lane.heading_at(s)


def test_humans_are_drawn_among_the_spawned_slots_and_are_never_agents():
    env = IntersectionVecEnv(num_envs=3, num_vehicles=24, human_vehicles=10, horizon=30)
    result = env.reset(seed=4)
    humans = env.drivers == HUMAN
    assert humans.sum(axis=1).tolist() == [10, 10, 10]
    assert not (result.active & humans).any() and (result.active == (env.drivers == POLICY)).all()
    first = humans.copy()
    assert not (first == first[0]).all()  # each env draws its own
    for _ in range(30):
        result = env.step(np.zeros((3, 24, 2)))
        done = set(result.episode_metrics)
        if not done:
            assert not result.reward[humans].any() and not result.cost[humans].any()
    assert done == {0, 1, 2}
    assert (env.drivers == HUMAN).sum(axis=1).tolist() == [10, 10, 10]
    assert not ((env.drivers == HUMAN) == first).all()  # the next episode draws again
    assert (result.active == (env.drivers == POLICY)).all()  # its agents are the new episode's


def test_a_human_stops_behind_a_standing_vehicle_without_touching_it(geo):
    env = IntersectionVecEnv(num_envs=1, num_vehicles=2, crash_mode="rigid")
    env.reset(seed=0)
    env.drivers = np.array([POLICY, HUMAN])
    route = route_id(env.geo, 0, 1, "straight")
    (x0, y0, h0), (x1, y1, h1) = on_route(env, route, 55.0), on_route(env, route, 10.0)
    env.place(0, x=[x0, x1], y=[y0, y1], heading=[h0, h1], speed=[0.0, 8.0], route=route)
    gaps, contacts = [], 0
    for _ in range(150):
        result = env.step(np.zeros((1, 2, 2)))  # the agent stands: throttle 0 at 0 m/s
        contacts += int(result.events["crash"][0, 0])
        gaps.append(np.hypot(env.state.x[0, 0] - env.state.x[0, 1], env.state.y[0, 0] - env.state.y[0, 1]))
    assert contacts == 0 and min(gaps) > env.config.vehicle_length
    assert abs(env.state.speed[0, 1]) < 0.05 and gaps[-1] < 12.0  # it closed up, and waits
    assert env.state.speed[0, 1] >= 0.0  # never reverses


@pytest.mark.parametrize("turn", TURN_NAMES)
def test_a_lone_human_follows_every_kind_of_route_to_its_end(turn):
    env = IntersectionVecEnv(num_envs=1, num_vehicles=1, horizon=400)
    env.reset(seed=0)
    env.drivers = np.array([HUMAN])
    lane = 0 if turn == "left" else 1
    route = route_id(env.geo, 2, lane, turn)
    x, y, h = on_route(env, route, 20.0)
    env.place(0, x=[x], y=[y], heading=[h], speed=[5.0], route=route)
    top, slowest, metrics = 0.0, np.inf, None
    for _ in range(400):
        result = env.step(np.zeros((1, 1, 2)))
        top = max(top, float(env.state.speed[0, 0]))
        if env.physics.measure(env.state).segment[0, 0] == 1:
            slowest = min(slowest, float(env.state.speed[0, 0]))
        if result.episode_metrics:
            metrics = result.episode_metrics[0]
            break
    assert metrics is not None and metrics["success"] == 1, metrics
    # highway-env's steering_control steers the heading, not the course (heading + slip angle): on the 8.75 m
    # right turn its centre runs 0.65 m inside the lane's and the rear inner corner crosses the kerb for
    # about 15 steps, at any speed or decision rate; elsewhere it stays on the road
    assert metrics["out_of_road"] <= (20 if turn == "right" else 0), metrics
    assert top == pytest.approx(env.config.human_target_speed, abs=0.3)
    if turn != "straight":  # it slowed for the turn
        turn_speed = env.humans.turn_speed[route]
        assert turn_speed < env.config.human_target_speed and slowest <= turn_speed + 0.5


def test_humans_on_crossing_routes_let_one_go_first():
    """Two humans that would meet in the box: one yields (its target speed 0 until the conflict is gone); no
    contact, both arrive."""
    env = IntersectionVecEnv(num_envs=1, num_vehicles=2, horizon=400)
    env.reset(seed=0)
    env.drivers = np.array([HUMAN, HUMAN])
    a, b = route_id(env.geo, 0, 1, "straight"), route_id(env.geo, 1, 1, "straight")
    # the same distance from where their paths cross
    (xa, ya, ha), (xb, yb, hb) = on_route(env, a, 45.0), on_route(env, b, 34.6)
    env.place(0, x=[xa, xb], y=[ya, yb], heading=[ha, hb], speed=[8.0, 8.0], route=[a, b])
    yielded, contacts, metrics = 0, 0, None
    for _ in range(400):
        result = env.step(np.zeros((1, 2, 2)))
        yielded += int(env.humans.yielding[0].any())
        contacts += int((env.state.touching[0]).any())
        if result.episode_metrics:
            metrics = result.episode_metrics[0]
            break
    assert yielded > 0 and contacts == 0
    assert metrics is not None and metrics["success"] == 2, metrics


def test_metrics_split_by_class_add_up_to_the_scenes():
    env = IntersectionVecEnv(num_envs=2, num_vehicles=24, human_vehicles=10, horizon=120)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    finished = []
    while len(finished) < 2:
        result = env.step(rng.uniform(-1, 1, (2, 24, 2)) * [0.3, 1.0])
        finished += list(result.episode_metrics.values())
    for m in finished:
        for key in ("success", "crash_vehicle", "out_of_road", "crashed_vehicles"):
            assert m[f"cav_{key}"] + m[f"human_{key}"] == m[key], key
        assert sum(m[f"crash_pairs_{p}"] for p in ("cav_cav", "cav_human", "human_human")) == m["crash_pairs"]
        assert m["cav_success_rate"] == m["cav_success"] / 14 and m["human_success_rate"] == m["human_success"] / 10
        assert m["cav_episode_steps"] == m["human_episode_steps"] == m["episode_steps"]
    assert sum(m["crash_pairs"] for m in finished) > 0 and sum(m["human_success"] for m in finished) > 0
    plain = IntersectionVecEnv(num_envs=1, num_vehicles=8, horizon=5)
    plain.reset(seed=0)
    for _ in range(5):
        result = plain.step(np.zeros((1, 8, 2)))
    assert not any(k.startswith(("cav_", "human_")) for k in result.episode_metrics[0])  # only with humans


def test_observe_human_marks_human_neighbours_in_one_more_feature():
    env = IntersectionVecEnv(num_envs=2, num_vehicles=16, human_vehicles=6, observe_human=True)
    result = env.reset(seed=1)
    f = len(NEIGHBOUR_FEATURES)
    assert env.neighbour_shape == (env.config.neighbours, f + 1) == result.neighbours.shape[2:]
    assert Dims.of(env.config).F == f + 1
    index = result.neighbour_index
    valid = index >= 0
    expected = np.take_along_axis(env.drivers == HUMAN, np.maximum(index, 0).reshape(2, -1), 1).reshape(index.shape)
    np.testing.assert_array_equal(result.neighbours[..., f], (expected & valid).astype(np.float32))
    assert result.neighbours[..., f][valid].any() and not result.neighbours[..., f][valid].all()
    np.testing.assert_array_equal(result.neighbours[..., :f],  # the kinematic features are as without the flag
                                  IntersectionVecEnv(num_envs=2, num_vehicles=16, human_vehicles=6).reset(seed=1)
                                  .neighbours)


def test_policy_groups_are_dealt_out_every_episode_and_measured_apart():
    env = IntersectionVecEnv(num_envs=2, num_vehicles=12, human_vehicles=2, horizon=40)
    env.policy_groups = [("a", 6), ("b", 4)]
    env.reset(seed=5)
    counts = lambda: [np.bincount(env.groups[e], minlength=3).tolist() for e in range(2)]
    assert counts() == [[6, 4, 2], [6, 4, 2]]
    assert ((env.groups == 2) == (env.drivers == HUMAN)).all()
    first, finished = env.groups.copy(), []
    while len(finished) < 2:
        finished += list(env.step(np.random.default_rng(1).uniform(-1, 1, (2, 12, 2)) * [0.3, 1]).episode_metrics
                         .values())
    assert counts() == [[6, 4, 2], [6, 4, 2]] and not (env.groups == first).all()
    for m in finished:
        assert m["a_success"] + m["b_success"] + m["human_success"] == m["success"]
        pairs = ("a_a", "a_b", "a_human", "b_b", "b_human", "human_human")
        assert sum(m[f"crash_pairs_{p}"] for p in pairs) == m["crash_pairs"]
    with pytest.raises(ValueError, match="add up to 9"):
        env.policy_groups = [("a", 5), ("b", 4)]


def test_eval_mixes_checkpoints_of_different_algorithms(tmp_path, forked_cli):
    def checkpoint(name, **sections):
        config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 6, "horizon": 30}, "algo": {"hidden": [8, 8]},
                                          **sections})
        learner = make_learner(config, torch.device("cpu"))
        save_checkpoint(tmp_path / name / "checkpoints", learner.modules, learner.optimizers, 1,
                        {"config": dump_config(config)})
        return tmp_path / name

    ppo = checkpoint("ppo")
    sac = checkpoint("sac", algo={"name": "sac", "policy": "ctce", "hidden": [8, 8]})
    done = forked_cli(["eval", "--mix", f"{ppo}=4", "--mix", f"{sac}=2", "--episodes", "2", "--envs", "2", "--json"])
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])["summary"]
    assert summary["ppo_success"]["episodes"] == summary["sac_success"]["episodes"] == 2
    assert "crash_pairs_ppo_sac" in summary
    other = checkpoint("other", scenario={"num_vehicles": 6, "horizon": 30, "observe_human": True})
    refused = forked_cli(["eval", "--mix", f"{ppo}=4", "--mix", f"{other}=2", "--episodes", "2"])
    assert refused.returncode != 0 and "trained on another observation: F 8 (the scene's 7)" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1


def test_pictures_and_recordings_mark_who_drives_each_vehicle(tmp_path):
    env = IntersectionVecEnv(num_envs=1, num_vehicles=12, human_vehicles=3, horizon=60)
    env.policy_groups = [("a", 5), ("b", 4)]
    env.reset(seed=2)
    recorder = McapRecorder(tmp_path / "mixed.mcap")
    for _ in range(25):
        actions = np.zeros((1, 12, 2)) + [0.0, 0.4]
        recorder.before_step(env, actions)
        recorder.after_step(env, env.step(actions))
    recorder.close()
    scene = scene_of(env)
    marks, legend = scene.marks()
    present = np.flatnonzero(env.state.present[0])
    assert set(marks) == set(present)  # two groups and humans: every vehicle says who drives it
    humans = [i for i in present if env.drivers[0, i] == HUMAN]
    assert humans and all(marks[i] == COLOURS["human"] for i in humans)
    assert {label for _, label in legend} == {"a", "b", "human"}
    for i in present:
        if env.drivers[0, i] == POLICY:
            assert marks[i] == GROUP_COLOURS[env.groups[0, i]]
    image = np.asarray(draw_frame(env, size=640))
    extent = scene.box_half + scene.arm_length - 8.0
    centre = lambda i: tuple(int(v) for v in _to_px(np.array([[scene.x[i], scene.y[i]]]), 640 / (2 * extent), 640)[0])
    shown = [i for i in humans if abs(scene.x[i]) < extent and abs(scene.y[i]) < extent]
    hits = sum(tuple(image[centre(i)[1], centre(i)[0]]) == COLOURS["human"] for i in shown)
    assert shown and hits >= len(shown) - 1  # a disc may lie under a vehicle drawn after it

    frames = list(read_frames(tmp_path / "mixed.mcap"))
    assert list(frames[-1].driver) == env.drivers[0].tolist() and list(frames[-1].class_names) == ["a", "b", "human"]
    assert list(frames[-1].class_label) == env.groups[0].tolist()
    assert gif_from_mcap(tmp_path / "mixed.mcap", tmp_path / "mixed.gif") == (len(frames) + 1) // 2

    plain = IntersectionVecEnv(num_envs=1, num_vehicles=12, horizon=60)
    plain.reset(seed=2)
    assert scene_of(plain).marks() == ({}, [])  # one policy and no humans: drawn as before


def partner_checkpoint(path, vehicles=6, **sections):
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": vehicles, "horizon": 40},
                                      "algo": {"hidden": [8, 8]}, **sections})
    torch.manual_seed(1)
    learner = make_learner(config, torch.device("cpu"))
    save_checkpoint(path / "checkpoints", learner.modules, learner.optimizers, 1, {"config": dump_config(config)})
    return path


def test_inference_answers_each_row_with_the_policy_the_request_names(tmp_path):
    """A pass over rows of the learning policy and of a partner: each policy on its own rows, as alone (a CTCE
    partner pools over its own group), the partner's action deterministic, the learner's other outputs zero
    on the partner's rows; a request naming a policy the replica does not serve is refused."""
    partner, _, _ = load_policy(partner_checkpoint(tmp_path / "sac", algo={"name": "sac", "policy": "ctce",
                                                                            "hidden": [8, 8]}))
    learning, _, config = load_policy(partner_checkpoint(tmp_path / "ppo"))
    env = IntersectionVecEnv(config.scenario, num_envs=2)
    env.policy_groups = [("learning", 4), ("sac", 2)]
    res = env.reset(seed=3)
    dims, payload = Dims.of(config.scenario), observation_request(Sender("actor", "r").header(), res, 1 << 24,
                                                                  env.groups)
    rows, _, who = batch_rows([parse_request(payload, dims, 1 << 24, "r", policies=2).arrays], "cpu")
    assert sorted(who.tolist()) == sorted(env.groups[res.active].tolist()) and set(who.tolist()) == {0, 1}
    out = forward([learning, partner], rows, who)
    for k, policy in enumerate((learning, partner)):
        mine = (env.groups == k) & res.active
        own_rows = rows_from_arrays(res.observation, res.neighbours, res.global_state, mine).select(
            torch.as_tensor(np.flatnonzero(mine.ravel())))
        if k == 1:
            alone = policy.act(own_rows, deterministic=True)
            np.testing.assert_allclose(out["action"][who == 1], alone["action"].numpy(), atol=1e-6)
            assert not out["log_prob"][who == 1].any()
        else:  # the learning rows' log-probabilities are its own policy's, of the actions it drew
            with torch.no_grad():
                own = policy.distribution(own_rows).log_prob(torch.as_tensor(out["action"][who == 0])).sum(-1)
            np.testing.assert_allclose(out["log_prob"][who == 0], own.numpy(), rtol=1e-5, atol=1e-5)
    with pytest.raises(WireError, match="policy 1 named, this replica serves 1"):
        parse_request(payload, dims, 1 << 24, "r", policies=1)
    own = learning_only(res, env.groups == 0)  # what the actor records: the learning group's steps alone
    assert (step_values(own, out, 0)["mask"] == (res.active & (env.groups == 0))).all()
    assert (env.groups[res.active & ~own.active] == 1).all() and (~own.active & res.active).any()


def test_training_beside_a_frozen_partner_policy(tmp_path):
    """`inference.partners`: a frozen checkpoint drives some of every scene's vehicles through the services
    while the learning policy trains on the rest; the evaluation measures both groups and the contacts
    between them, and a partner that cannot read the scene is refused before anything starts."""
    partner = partner_checkpoint(tmp_path / "sac", algo={"name": "sac", "policy": "ctce", "hidden": [8, 8]})
    tiny = ["--set", "scenario.num_vehicles=6", "--set", "scenario.horizon=40", "--set", "actor.num_envs=2",
            "--set", "actor.segment_horizon=16", "--set", "buffer.batch_sequences=8", "--set", "ppo.epochs=1",
            "--set", "algo.hidden=[16, 16]", "--set", "metrics.port=0", "--set", "run.eval_envs=2",
            "--set", f"run.runs_dir={tmp_path}", "--set", "run.eval_episodes=2"]
    train = lambda name, entry: subprocess.run(
        [sys.executable, "-m", "optima.cli", "train", "--budget", "15s", "--name", name, *tiny,
         "--set", f"inference.partners=[{json.dumps(entry)}]"], capture_output=True, text=True, timeout=600)
    done = train("beside", f"{partner}=2")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    summary = json.loads((tmp_path / "beside" / "eval.json").read_text())["summary"]
    assert summary["learning_success"]["episodes"] == summary["sac_success"]["episodes"] == 2
    assert "crash_pairs_learning_sac" in summary
    log = (tmp_path / "beside" / "logs" / "inference-0.log").read_text()
    assert "beside partner sac (2 vehicles)" in log
    other = partner_checkpoint(tmp_path / "other", scenario={"num_vehicles": 6, "observe_human": True})
    refused = train("refused", f"{other}=2")
    assert refused.returncode != 0 and "inference.partners" in refused.stderr
    assert "trained on another observation" in refused.stderr and "Traceback" not in refused.stderr
    assert not (tmp_path / "refused").exists()
