"""AV-WaN: the acoustic map fed from spectrograms, the waypoint mask, options (STOP, arrival, unreachable, the
10-step cap), decision transitions that sum their env steps' rewards, training and evaluation, bad checkpoints.

How the tests were checked to fail: writing every intensity instead of averaging (the acoustic-map test), masking
only the waypoint's own cell (an enclosed free waypoint is then allowed), dropping the arrival check (the option
walks on past its waypoint), checking reachability only on arrival (the walled-off test), a cap of 11 steps, and
storing the last env step's reward instead of the sum (the transition test) each make one of these tests fail.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from savibench_agents.avwan import MASKED_LOGIT, AvwanAgent

from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.errors import SavibenchError
from savibench.evaluate import run_episodes, temporal_gap
from savibench.mapping import LATTICE_STEPS, OBSTACLE, lattice_pose, received_intensity
from savibench.planning import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT
from savibench.sim.audio import spectrogram
from savibench.tasks import load_task
from savibench.train.checkpoint import load_checkpoint, save_checkpoint
from savibench.train.options import OptionVectorEnv
from savibench.train.rollout import RolloutStorage
from savibench.train.trainer import TrainConfig, Trainer
from savibench.train.waypoints import (
    ACOUSTIC_MAP,
    GEOMETRIC_MAP,
    MAX_OPTION_STEPS,
    STOP_WAYPOINT,
    WAYPOINT_MASK,
    WaypointController,
    WaypointWalker,
    map_sizes,
)

QUARTER = np.pi / 2
NOTHING_SEEN = np.ones((64, 64, 1), dtype=np.float32)
SILENT = np.zeros((65, 26, 2), dtype=np.float32)
CPU_MAPS = map_sizes("cpu")


def waypoint(ahead: int, right: int) -> int:
    """The action index of the waypoint ``ahead`` m in front of and ``right`` m to the right of the agent."""
    return (4 - ahead) * 9 + (4 + right)


def noise(mean_square: float, seed: int = 0) -> np.ndarray:
    """The spectrogram of binaural white noise of this mean square."""
    return spectrogram(np.random.default_rng(seed).normal(0.0, mean_square**0.5, (2, 16000)))


def after(pose: np.ndarray, action: int) -> np.ndarray:
    """The pose an action leads to on an empty lattice."""
    f, r, quarter = lattice_pose(pose)
    if action == MOVE_FORWARD:
        f, r = f + LATTICE_STEPS[quarter][0], r + LATTICE_STEPS[quarter][1]
    quarter += {TURN_LEFT: 1, TURN_RIGHT: -1}.get(action, 0)
    return np.array([f, r, quarter * QUARTER, pose[3] + 1])


def walk(walker: WaypointWalker, pose: np.ndarray, limit: int = 20) -> tuple[list[int], np.ndarray]:
    """Step a walker's option on an empty lattice until it ends: the actions taken and the final pose."""
    actions = []
    for _ in range(limit):
        walker.observe(NOTHING_SEEN, pose, SILENT)
        action = walker.next_action(pose)
        if action is None:
            return actions, pose
        actions.append(action)
        pose = after(pose, action)
    raise AssertionError("the option did not end")


def block(walker: WaypointWalker, node: tuple[int, int]) -> None:
    """Mark the 0.1 m cells around a lattice node as obstacles (explored), as a seen piece of furniture; the
    walker's next view reports them as the obstacles it mapped, as a real view would."""
    occupancy = walker.navigator.map
    a, b = occupancy.cells(np.array([node], dtype=float))[0]
    before = occupancy.obstacle.copy()
    occupancy.explored[a - 2 : a + 3, b - 2 : b + 3] = occupancy.obstacle[a - 2 : a + 3, b - 2 : b + 3] = True
    a0, a1, b0, b1 = occupancy.bounds or (a, a, b, b)
    occupancy.bounds = (min(a0, a - 2), max(a1, a + 2), min(b0, b - 2), max(b1, b + 2))  # as add_view keeps them
    shown, view = np.argwhere(occupancy.obstacle & ~before), occupancy.add_view

    def view_showing_them(depth, pose):
        occupancy.add_view = view
        return np.concatenate([view(depth, pose), shown])

    occupancy.add_view = view_showing_them


def test_the_acoustic_map_takes_the_heard_intensity_then_averages_and_halves_on_silence():
    walker = WaypointWalker(CPU_MAPS)
    assert not walker.acoustic.intensity.any()
    start = np.array([0.0, 0.0, 0.0, 0.0])
    walker.observe(NOTHING_SEEN, start, noise(1e-4))
    first = walker.acoustic.egocentric_crop(start, 20)[10, 10]
    assert 0.7e-4 < first < 1.1e-4 and walker.sounding
    walker.observe(NOTHING_SEEN, start, noise(9e-4, seed=1))  # the same step again: mapped once
    assert walker.acoustic.egocentric_crop(start, 20)[10, 10] == first
    turned = np.array([0.0, 0.0, QUARTER, 1.0])
    walker.observe(NOTHING_SEEN, turned, noise(9e-4, seed=1))
    second = walker.acoustic.egocentric_crop(turned, 20)[10, 10]
    heard = received_intensity(noise(9e-4, seed=1))
    assert 0.7e-3 < heard < 1.1e-3 and second == pytest.approx(0.5 * first + 0.5 * heard)
    walker.observe(NOTHING_SEEN, np.array([0.0, 0.0, QUARTER, 2.0]), SILENT)
    assert walker.acoustic.egocentric_crop(turned, 20)[10, 10] == pytest.approx(0.5 * second)
    assert not walker.sounding
    ahead = np.array([1.0, 0.0, QUARTER, 3.0])  # one node ahead of the start, turned left: silent there
    walker.observe(NOTHING_SEEN, ahead, SILENT)
    crop = walker.features(np.array([0.0, 0.0, QUARTER, 3.0]))[ACOUSTIC_MAP]
    assert crop.shape == (20, 20) and crop[10, 10] > 0 and crop[10, 11] == 0  # never heard a sound at (1, 0)
    facing_back = walker.features(np.array([1.0, 0.0, np.pi, 3.0]))[ACOUSTIC_MAP]
    assert facing_back[9, 10] == pytest.approx(0.5 * second)  # the start node is now 1 m ahead: row 9


def test_the_geometric_crop_is_pooled_and_turned_to_the_heading():
    walker = WaypointWalker(CPU_MAPS)
    block(walker, (3, 0))  # 3 m ahead of the start
    crop = walker.features(np.array([0.0, 0.0, 0.0, 0.0]))[GEOMETRIC_MAP]
    assert crop.shape == (100, 100) and crop.dtype == np.int8
    rows, cols = np.nonzero(crop == OBSTACLE)
    assert rows.mean() == pytest.approx(50 - 15, abs=1) and cols.mean() == pytest.approx(50, abs=1)  # 0.2 m cells
    rows, cols = np.nonzero(walker.features(np.array([0.0, 0.0, QUARTER, 0.0]))[GEOMETRIC_MAP] == OBSTACLE)
    assert rows.mean() == pytest.approx(50, abs=1) and cols.mean() == pytest.approx(50 + 15, abs=1)  # on the right


def test_the_waypoint_mask_forbids_obstacles_and_walled_off_waypoints_and_never_the_centre():
    walker = WaypointWalker(CPU_MAPS)
    pose = np.array([0.0, 0.0, 0.0, 0.0])
    assert walker.features(pose)[WAYPOINT_MASK].all()  # an unexplored map is free everywhere
    block(walker, (2, 0))  # furniture on the node 2 m ahead
    for node in ((1, 3), (-1, 3), (0, 4), (0, 2)):  # the four neighbours of the node 3 m to the right
        block(walker, node)
    mask = walker.features(pose)[WAYPOINT_MASK]
    assert not mask[waypoint(2, 0)] and not mask[waypoint(0, 3)]  # the walled-off node itself is free
    assert mask[STOP_WAYPOINT] and mask.sum() == 81 - 6
    for node in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        block(walker, node)
    only = walker.features(pose)[WAYPOINT_MASK]
    assert only[STOP_WAYPOINT] and only.sum() == 1
    policy = AvwanAgent.build_policy("cpu")
    inputs = {key: torch.as_tensor(value)[None] for key, value in walker.features(pose).items()}
    inputs.update(spectrogram=torch.zeros(1, 65, 26, 2))
    output = policy.step(policy.prepare(inputs), policy.initial_state(1), torch.ones(1))
    assert (output.logits[0, ~torch.as_tensor(only)] == MASKED_LOGIT).all()
    assert torch.softmax(output.logits, -1)[0, STOP_WAYPOINT] == 1.0


def test_the_centre_waypoint_stops_and_an_option_ends_on_arrival():
    walker = WaypointWalker(CPU_MAPS)
    pose = np.array([0.0, 0.0, 0.0, 0.0])
    walker.observe(NOTHING_SEEN, pose, SILENT)
    walker.begin(STOP_WAYPOINT, pose)
    assert walker.next_action(pose) == STOP
    walker = WaypointWalker(CPU_MAPS)
    walker.begin(waypoint(1, 2), pose)
    actions, end = walk(walker, pose)
    assert actions == [MOVE_FORWARD, TURN_RIGHT, MOVE_FORWARD, MOVE_FORWARD]  # the fewest turns
    assert lattice_pose(end)[:2] == (1, 2)  # it stops asking for actions on arrival


def test_an_option_ends_when_its_waypoint_becomes_unreachable_and_after_ten_env_steps():
    walker = WaypointWalker(CPU_MAPS)
    pose = np.array([0.0, 0.0, 0.0, 0.0])
    walker.begin(waypoint(3, 0), pose)
    walker.observe(NOTHING_SEEN, pose, SILENT)
    assert walker.next_action(pose) == MOVE_FORWARD
    pose = after(pose, MOVE_FORWARD)
    for node in ((4, 0), (2, 0), (3, 1), (3, -1)):  # the next view shows the waypoint walled in
        block(walker, node)
    walker.observe(NOTHING_SEEN, pose, SILENT)
    assert walker.next_action(pose) is None and walker.waypoint is None
    walker = WaypointWalker(CPU_MAPS)
    pose = np.array([0.0, 0.0, 0.0, 0.0])
    for right in range(-8, 4):  # a wall 2 m ahead, open 4 m to the right: a 13-action detour to 3 m ahead
        block(walker, (2, right))
    walker.begin(waypoint(3, 0), pose)
    actions, end = walk(walker, pose)
    assert len(actions) == MAX_OPTION_STEPS and lattice_pose(end)[:2] != (3, 0)


def allowed_move(mask: np.ndarray) -> int:
    """The first waypoint the mask allows other than STOP."""
    return int(next(k for k in np.flatnonzero(mask) if k != STOP_WAYPOINT))


@pytest.fixture(scope="module")
def runtime():
    return TaskRuntime("unheard", split="train", episode_count=1)


def test_a_decision_transition_sums_the_rewards_of_its_env_steps(runtime, monkeypatch):
    keys = ("depth", "pose", "spectrogram")
    options = OptionVectorEnv(WaypointController(2, CPU_MAPS), 2, runtime=runtime, observation_keys=keys)
    plain = BatchedAudioNavEnv(2, runtime=runtime, observation_keys=keys)
    observations, _ = options.reset(seed=5)
    plain.reset(seed=5)
    taken: list[tuple[np.ndarray, list[int]]] = []
    stepped = options.batch.step

    def recording(actions, envs, **kwargs):
        taken.append((np.array(actions), list(envs)))
        return stepped(actions, envs, **kwargs)

    monkeypatch.setattr(options.batch, "step", recording)
    storage = RolloutStorage(4, {WAYPOINT_MASK: torch.as_tensor(observations[WAYPOINT_MASK])}, {"h": torch.zeros(2, 1)})
    for decisions in ([waypoint(4, 0), waypoint(0, -3)], [waypoint(-2, 1), waypoint(3, 3)]):
        decisions = [d if observations[WAYPOINT_MASK][k, d] else allowed_move(observations[WAYPOINT_MASK][k])
                     for k, d in enumerate(decisions)]
        taken.clear()
        observations, rewards, terminated, truncated, infos = options.step(np.array(decisions))
        summed = np.zeros(2, dtype=np.float32)
        for actions, envs in taken:
            step_rewards, *_ = plain.batch.step(actions, envs, with_infos=False)
            summed[envs] += step_rewards
        assert infos["env_steps"].tolist() == [sum(env in envs for _, envs in taken) for env in range(2)]
        assert (infos["env_steps"] >= 1).all() and (infos["env_steps"] <= MAX_OPTION_STEPS).all()
        storage.insert(torch.zeros(2, dtype=torch.long), torch.zeros(2), torch.zeros(2), torch.as_tensor(rewards),
                       {WAYPOINT_MASK: torch.as_tensor(observations[WAYPOINT_MASK])},
                       torch.as_tensor(~(terminated | truncated), dtype=torch.float32))
        np.testing.assert_allclose(storage.rewards[storage.steps - 1].numpy(), summed, rtol=1e-6)
        assert observations[GEOMETRIC_MAP].shape == (2, 100, 100) and observations[ACOUSTIC_MAP].shape == (2, 20, 20)
    for env in range(2):
        assert plain.batch.states[env].node == options.batch.states[env].node


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Two updates of 2 envs x 8 waypoint decisions with AV-WaN's PPO settings on one train episode."""
    run_dir = tmp_path_factory.mktemp("avwan-run")
    ppo = dataclasses.replace(AvwanAgent.train_preset("cpu", _cpu_preset()).ppo, rollout_steps=8)
    config = TrainConfig(agent="avwan", task="unheard", preset="cpu", steps=150, num_envs=2, episodes=1, val_every=0,
                         ppo=ppo)
    trainer = Trainer(config, run_dir)
    records = []
    trainer.run(records.append)
    return trainer, records, run_dir


def _cpu_preset():
    from savibench.train.trainer import TRAIN_PRESETS

    return TRAIN_PRESETS["cpu"]


def test_training_counts_env_steps_and_decays_the_learning_rate(trained):
    trainer, records, _ = trained
    assert trainer.config.ppo.clip == 0.1 and trainer.config.ppo.linear_lr_decay
    assert len(records) >= 2 and all(r["decisions"] == 16 for r in records)
    assert records[-1]["steps"] >= 150 and all(r["steps"] - p["steps"] > r["decisions"]
                                               for p, r in zip([{"steps": 0}, *records], records, strict=False))
    assert trainer.ppo.optimizer.param_groups[0]["lr"] < trainer.config.ppo.lr
    assert AvwanAgent.train_preset("cpu", _cpu_preset()).num_envs == 8


def test_a_trained_checkpoint_evaluates_step_by_step_and_reports_its_temporal_gap(trained, runtime):
    _, _, run_dir = trained
    agent = AvwanAgent(str(run_dir / "checkpoint.pt"))
    records = []
    run_episodes(agent, runtime, runtime.episodes, 0, False, 1, records.append)
    assert len(records) == 1 and len(records[0]["actions"]) >= 1
    stats = records[0]["agent_stats"]
    assert 0 < stats["sounding_decisions"] <= stats["sounding_steps"] <= len(records[0]["actions"])
    gap = temporal_gap(records)
    assert gap == 1.0 - stats["sounding_decisions"] / stats["sounding_steps"]


def test_the_temporal_gap_pools_the_sounding_steps_of_every_episode_that_counts_them():
    records = [{"agent_stats": {"sounding_steps": 30, "sounding_decisions": 3}},
               {"agent_stats": {"sounding_steps": 10, "sounding_decisions": 5}}, {}]
    assert temporal_gap(records) == 1.0 - 8 / 40  # pooled over steps, not a mean of per-episode gaps (0.7)
    assert temporal_gap([{}, {"agent_stats": {"sounding_steps": 0, "sounding_decisions": 0}}]) is None


def test_a_checkpoint_of_other_maps_is_refused_in_one_line(trained, tmp_path):
    _, _, run_dir = trained
    payload = load_checkpoint(run_dir / "checkpoint.pt")
    payload["policy"]["map_geometry"] = torch.tensor([400, 1, 20, 9])
    save_checkpoint(tmp_path / "other.pt", payload)
    with pytest.raises(SavibenchError) as error:
        AvwanAgent(str(tmp_path / "other.pt"))
    assert "400 cells" in str(error.value) and "'cpu'" in str(error.value) and "\n" not in str(error.value)
    payload["preset"] = "paper"
    payload["policy"]["map_geometry"] = torch.tensor([200, 2, 20, 9])
    save_checkpoint(tmp_path / "paper.pt", payload)
    with pytest.raises(SavibenchError, match="preset 'paper'"):
        AvwanAgent(str(tmp_path / "paper.pt"))


def test_on_the_distractor_task_the_target_category_joins_the_state_features():
    keys = AvwanAgent.observation_keys_for(load_task("distractor").observations)
    assert "category" in keys and "category" not in AvwanAgent.observation_keys_for(load_task("unheard").observations)
    torch.manual_seed(0)
    policy = AvwanAgent.build_policy("cpu", keys)
    assert policy.encoder.output_size == 3 * 128 + 21
    walker = WaypointWalker(CPU_MAPS)
    inputs = {key: torch.as_tensor(value)[None] for key, value in walker.features(np.zeros(4)).items()}
    inputs.update(spectrogram=torch.as_tensor(noise(1e-4))[None], category=torch.zeros(1, 21))
    values = []
    for category in (3, 10):
        inputs["category"] = torch.nn.functional.one_hot(torch.tensor([category]), 21)
        values.append(policy.step(policy.prepare(inputs), policy.initial_state(1), torch.ones(1)).values)
    assert not torch.equal(values[0], values[1])
