"""Leaderboard: replay catches every kind of tampering, accepted files land on the board, compare is paired."""

from __future__ import annotations

import copy
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from savibench import __version__
from savibench import leaderboard as boards
from savibench.cli import app as cli_app
from savibench.cli.leaderboard import app
from savibench.envs.runtime import TaskRuntime
from savibench.episodes import episodes_hash, scene_episodes
from savibench.errors import SavibenchError
from savibench.evaluate import run_episodes
from savibench.metrics import METRICS, aggregate
from savibench.results import SCHEMA_VERSION, load_results, save_results
from savibench.sim.presets import GENERATOR_VERSION
from savibench.sim.scene import navigation_scene, parse_scene_id


class ScriptedAgent:
    """By episode seed: the oracle's path; the oracle's path without its STOP (wandering on, STOP at step 60);
    or random moves until truncation."""

    name = "scripted"
    version = "1.0"
    observation_keys: tuple[str, ...] = ()
    privileged_keys = ("oracle_action",)

    def __init__(self) -> None:
        self.rngs: dict[int, np.random.Generator] = {}
        self.modes: dict[int, int] = {}
        self.steps: dict[int, int] = {}
        self.arrived: dict[int, bool] = {}

    def begin_episode(self, env_index: int, seed: int) -> None:
        self.rngs[env_index] = np.random.default_rng(seed)
        self.modes[env_index], self.steps[env_index], self.arrived[env_index] = seed % 3, 0, False

    def _action(self, slot: int, oracle_action: int) -> int:
        self.steps[slot] += 1
        random_move = int(self.rngs[slot].integers(1, 4))
        if self.modes[slot] == 0:
            return oracle_action
        if self.modes[slot] == 1:
            # once on a view point it wanders off at random (g3 homes have few view points per object, so
            # hovering by the oracle's side would end nearly every such episode on one)
            self.arrived[slot] = self.arrived[slot] or oracle_action == 0
            return 0 if self.steps[slot] >= 60 else (random_move if self.arrived[slot] else oracle_action)
        return random_move

    def act(self, env_indices, observations, privileged):
        return np.array([self._action(i, facts["oracle_action"]) for i, facts in zip(env_indices, privileged,
                                                                                     strict=True)])


def without_views(runtime: TaskRuntime) -> TaskRuntime:
    """Give ``runtime`` its scenes built without views: the scripted agent observes nothing (fast)."""
    for scene_id in sorted({e.scene_id for e in runtime.episodes}):
        preset, split, index = parse_scene_id(scene_id)
        runtime.scenes[scene_id] = navigation_scene(split, index, preset)
    return runtime


def two_scene_runtime(per_scene: int = 7) -> TaskRuntime:
    """The unheard task on ``per_scene`` episodes in each of the first two test scenes."""
    scenes = [navigation_scene("test", index, "cpu") for index in (0, 1)]
    episodes = [e for k, scene in enumerate(scenes) for e in scene_episodes(scene, per_scene, np.random.default_rng(k))]
    return without_views(TaskRuntime("unheard", episodes=episodes))


def small_task_runtime() -> TaskRuntime:
    """The unheard task's own 2-episode dataset (one episode in each of the first two test scenes)."""
    return without_views(TaskRuntime("unheard", episode_count=2))


def scripted_results(runtime: TaskRuntime, seed: int = 0, perfect_stopping: bool = False) -> dict:
    """A complete results dict of :class:`ScriptedAgent` on every episode of ``runtime``."""
    records: list[dict] = []
    run_episodes(ScriptedAgent(), runtime, runtime.episodes, seed, perfect_stopping, 4, records.append)
    order = {e.episode_id: k for k, e in enumerate(runtime.episodes)}
    records.sort(key=lambda r: order[r["episode_id"]])
    return {
        "schema_version": SCHEMA_VERSION, "savibench_version": __version__,
        "agent": {"name": "scripted", "version": "1.0", "distribution": "tests", "checkpoint": None,
                  "checkpoint_sha256": None},
        "task": "unheard", "split": "test", "preset": "cpu",
        "dataset": {"episodes_hash": episodes_hash(runtime.episodes), "num_task_episodes": len(runtime.episodes),
                    "sound_bank": None, "sound_bank_hash": None},
        "simulator": {"generator_version": GENERATOR_VERSION, "acoustics_version": "-", "ray_backend": "-"},
        "seed": seed, "perfect_stopping": perfect_stopping,
        "privileged_keys": ["oracle_action"] + (["on_view_point"] if perfect_stopping else []),
        "budget": {"training_steps": None}, "hardware": {}, "date": "2026-01-01T00:00:00+00:00",
        "wall_seconds": 0.0, "complete": True, "aggregate": aggregate(records, seed=seed), "episodes": records,
    }


@pytest.fixture(scope="module")
def runtime() -> TaskRuntime:
    return two_scene_runtime()


@pytest.fixture(scope="module")
def results(runtime) -> dict:
    return scripted_results(runtime)


def first_success(results: dict) -> dict:
    return next(r for r in results["episodes"] if r["success"] == 1.0)


def test_fixture_covers_success_failure_and_truncation(results):
    lengths = {len(r["actions"]) for r in results["episodes"] if not r["success"]}
    assert any(r["success"] for r in results["episodes"])
    assert 500 in lengths and min(lengths) < 500


def test_results_file_round_trip_replays_clean(tmp_path, runtime, results):
    path = tmp_path / "results.json"
    save_results(path, results)
    loaded = load_results(path)
    assert loaded == results
    assert boards.replay(loaded, runtime) == []
    assert boards.replay(loaded, runtime, num_envs=1) == []


def test_replay_rebuilds_the_runtime_from_the_file():
    small = small_task_runtime()
    assert {e.scene_id for e in small.episodes} == {"cpu-test-00", "cpu-test-01"}
    assert boards.replay(scripted_results(small)) == []


def _stop_removed(results: dict) -> None:
    first_success(results)["actions"][-1] = 2


def _action_after_stop(results: dict) -> None:
    first_success(results)["actions"].append(1)


def _metric_edited(results: dict) -> None:
    results["episodes"][1]["dtg"] += 0.5


def _aggregate_edited(results: dict) -> None:
    results["aggregate"]["success"]["mean"] += 0.01


def _unknown_episode(results: dict) -> None:
    results["episodes"][0]["episode_id"] = "cpu-test-00-99999"


@pytest.mark.parametrize(("tamper", "first"), [
    (_stop_removed, "actions still running after all"),
    (_action_after_stop, "actions ended after action"),
    (_metric_edited, "dtg stored"),
    (_aggregate_edited, "aggregate.success.mean: stored"),
    (_unknown_episode, "unknown episode id"),
])
def test_tampered_file_is_refused(tmp_path, runtime, results, tamper, first):
    tampered = copy.deepcopy(results)
    tamper(tampered)
    path = tmp_path / "tampered.json"
    save_results(path, tampered)
    with pytest.raises(SavibenchError, match=r"disagrees with the file in \d+ places?, first") as caught:
        boards.submit(path, tmp_path / "boards", runtime=runtime)
    assert first in str(caught.value) and "\n" not in str(caught.value)
    assert not (tmp_path / "boards").exists()


def test_incomplete_file_is_refused(tmp_path, runtime, results):
    path = tmp_path / "partial.json"
    save_results(path, {**results, "complete": False})
    with pytest.raises(SavibenchError, match="incomplete"):
        boards.submit(path, tmp_path / "boards", runtime=runtime)


def test_clean_file_is_accepted_as_replayed(tmp_path, runtime, results):
    path, root = tmp_path / "results.json", tmp_path / "boards"
    save_results(path, results)
    entry = boards.submit(path, root, runtime=runtime)
    assert entry["status"] == "replayed" and "not installed" in entry["status_detail"]
    assert (root / entry["results"]).read_bytes() == path.read_bytes()
    assert re.fullmatch(r"results/unheard/scripted-[0-9a-f]{12}\.json", entry["results"])
    board = json.loads((root / "unheard.json").read_text())
    assert board["task"] == "unheard" and board["entries"] == [entry]
    assert entry["aggregate"] == results["aggregate"] and entry["num_episodes"] == len(results["episodes"])
    assert entry["dataset"] == results["dataset"]["episodes_hash"]
    markdown = (root / "unheard.md").read_text()
    row = next(line for line in markdown.splitlines() if line.startswith("| 1 |"))
    success = results["aggregate"]["success"]
    assert f"{success['mean'] * 100:.1f} [{success['ci_low'] * 100:.1f}, {success['ci_high'] * 100:.1f}]" in row
    assert "| replayed |" in row and "privileged: oracle_action" in row


def test_resubmission_replaces_its_entry_and_stopping_settings_are_separate(tmp_path, runtime, results):
    root = tmp_path / "boards"
    for name, data in (("a", results), ("b", scripted_results(runtime, seed=1)),
                       ("c", scripted_results(runtime, perfect_stopping=True))):
        save_results(tmp_path / f"{name}.json", data)
        boards.submit(tmp_path / f"{name}.json", root, verify=False, runtime=runtime)
    entries = boards.load_board("unheard", root)["entries"]
    assert sorted(boards.entry_label(e) for e in entries) == ["scripted", "scripted+perfect-stopping"]
    assert next(e for e in entries if not e["perfect_stopping"])["results"].endswith(".json")
    assert len(list((root / "results" / "unheard").iterdir())) == 2
    ranked = [line.split(" | ")[1] for line in (root / "unheard.md").read_text().splitlines()
              if re.match(r"\| \d+ \|", line)]
    success = {boards.entry_label(e): e["aggregate"]["success"]["mean"] for e in entries}
    ranked_success = [success[r.split()[0]] for r in ranked]
    assert sorted(r.split()[0] for r in ranked) == sorted(success)  # both entries shown
    assert ranked_success == sorted(ranked_success, reverse=True)  # ranked by Success (ties in either order)
    assert boards.show("unheard", root).row_count == 2


@pytest.mark.skipif(sys.platform == "win32", reason="the boards' lock is POSIX flock; Windows has none")
def test_a_submission_waits_for_one_in_progress_and_neither_entry_is_lost(tmp_path, runtime, results):
    import threading
    import time

    root = tmp_path / "boards"
    save_results(tmp_path / "a.json", results)
    save_results(tmp_path / "b.json", scripted_results(runtime, perfect_stopping=True))
    boards.submit(tmp_path / "a.json", root, verify=False, runtime=runtime)
    with boards._board_lock(root):  # another process is between reading the board and writing it
        waiting = threading.Thread(target=boards.submit, args=(tmp_path / "b.json", root),
                                   kwargs={"verify": False, "runtime": runtime})
        waiting.start()
        deadline = time.monotonic() + 60.0  # until it has replayed and stored its file, just before the lock
        while len(list((root / "results" / "unheard").glob("*.json"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        waiting.join(timeout=1.0)
        assert waiting.is_alive()  # blocked on the lock, the board untouched
        assert len(boards.load_board("unheard", root)["entries"]) == 1
    waiting.join(timeout=30.0)
    labels = sorted(boards.entry_label(e) for e in boards.load_board("unheard", root)["entries"])
    assert labels == ["scripted", "scripted+perfect-stopping"]


def test_rerun_with_identical_actions_is_verified(tmp_path, runtime, results, monkeypatch):
    runs = []

    def fake_evaluate(config):
        runs.append(config)
        return {"episodes": copy.deepcopy(results["episodes"])}

    monkeypatch.setattr(boards, "get_plugin", lambda name: name)
    monkeypatch.setattr(boards, "evaluate", fake_evaluate)
    path = tmp_path / "results.json"
    save_results(path, results)
    assert boards.submit(path, tmp_path / "boards", runtime=runtime)["status"] == "verified"
    assert (runs[0].agent, runs[0].num_episodes, runs[0].seed, runs[0].perfect_stopping) == (
        "scripted", len(results["episodes"]), 0, False)

    def other_actions(config):
        episodes = copy.deepcopy(results["episodes"])
        episodes[2]["actions"][0] = 3 - episodes[2]["actions"][0] % 2
        return {"episodes": episodes}

    monkeypatch.setattr(boards, "evaluate", other_actions)
    entry = boards.submit(path, tmp_path / "boards", runtime=runtime)
    assert entry["status"] == "replayed" and results["episodes"][2]["episode_id"] in entry["status_detail"]


def test_missing_checkpoint_is_not_verified(results, monkeypatch):
    monkeypatch.setattr(boards, "get_plugin", lambda name: name)
    with_checkpoint = {**results, "agent": {**results["agent"], "checkpoint": "/nonexistent/ckpt.pt"}}
    status, detail = boards.verify_by_rerun(with_checkpoint)
    assert status == "replayed" and "not available" in detail


def test_compare_is_paired_over_shared_episodes(tmp_path, runtime, results):
    root = tmp_path / "boards"
    stopping = scripted_results(runtime, perfect_stopping=True)
    for name, data in (("plain", results), ("stopping", stopping)):
        save_results(tmp_path / f"{name}.json", data)
        boards.submit(tmp_path / f"{name}.json", root, verify=False, runtime=runtime)
    for metric in METRICS:
        same = boards.compare("unheard", "scripted", "scripted", root, metric)
        assert (same.mean, same.ci_low, same.ci_high, same.excludes_zero) == (0.0, 0.0, 0.0, False)
    diff = boards.compare("unheard", "scripted+perfect-stopping", "scripted", root, "success")
    pairs = zip(stopping["episodes"], results["episodes"], strict=True)
    by_hand = np.mean([with_stop["success"] - plain["success"] for with_stop, plain in pairs])
    assert diff.mean > 0 and diff.mean == pytest.approx(by_hand)
    assert (diff.n_episodes, diff.n_scenes) == (len(results["episodes"]), 2)
    with pytest.raises(SavibenchError, match="Did you mean"):
        boards.compare("unheard", "scripte", "scripted", root)
    other = scripted_results(small_task_runtime())
    other["agent"]["name"] = "other"
    save_results(tmp_path / "other.json", other)
    boards.submit(tmp_path / "other.json", root, verify=False)
    with pytest.raises(SavibenchError, match="different episode datasets"):
        boards.compare("unheard", "other", "scripted", root)


def test_cli_submit_show_compare(tmp_path):
    small = small_task_runtime()
    path, root = tmp_path / "small.json", tmp_path / "boards"
    save_results(path, scripted_results(small))
    runner = CliRunner(env={"COLUMNS": "200"})
    submitted = runner.invoke(app, ["submit", str(path), "--root", str(root)])
    assert submitted.exit_code == 0, submitted.output
    assert "replayed" in submitted.output and (root / "unheard.md").exists()
    shown = runner.invoke(app, ["show", "--task", "unheard", "--root", str(root)])
    assert shown.exit_code == 0 and "scripted" in shown.output
    compared = runner.invoke(app, ["compare", "--task", "unheard", "scripted", "scripted", "--root", str(root)])
    assert compared.exit_code == 0 and "+0.0 pts" in compared.output
    missing = runner.invoke(app, ["show", "--task", "heard", "--root", str(root)])
    assert isinstance(missing.exception, SavibenchError)


def test_a_shipped_checkpoint_is_matched_by_hash_wherever_the_agent_is_installed():
    import hashlib

    from savibench_agents.chen import ChenAgent

    from savibench.leaderboard import _checkpoint_problem

    digest = hashlib.sha256(Path(ChenAgent.default_checkpoint).read_bytes()).hexdigest()
    shipped = {"name": "chen", "checkpoint": None, "checkpoint_shipped": True, "checkpoint_sha256": digest}
    assert _checkpoint_problem(shipped, "unheard") is None
    assert "does not ship" in _checkpoint_problem({**shipped, "checkpoint_sha256": "0" * 64}, "unheard")


def test_an_agent_ships_its_distractor_weights_for_the_distractor_task_and_results_record_them(tmp_path):
    import hashlib

    from savibench_agents.gan import GanAgent

    from savibench.agents import make_agent, shipped_checkpoint
    from savibench.evaluate import EvalConfig, evaluate
    from savibench.leaderboard import _checkpoint_problem
    from savibench.tasks import load_task, tasks_dir

    distractor = shipped_checkpoint(GanAgent, "distractor")
    assert distractor != GanAgent.default_checkpoint == shipped_checkpoint(GanAgent, "unheard")
    # the other tasks that observe the target's category take the distractor model too; heard does not
    assert shipped_checkpoint(GanAgent, "matrix") == shipped_checkpoint(GanAgent, "adversarial") == distractor
    assert shipped_checkpoint(GanAgent, "heard") == GanAgent.default_checkpoint
    mine = tmp_path / "mine.toml"  # a user's own distractor task file, named as no built-in task
    mine.write_text((tasks_dir() / "distractor.toml").read_text().replace('name = "distractor"', 'name = "mine"'))
    assert shipped_checkpoint(GanAgent, load_task(str(mine))) == distractor
    assert shipped_checkpoint(GanAgent, "mine") == GanAgent.default_checkpoint  # by name alone: not known
    assert make_agent(GanAgent, None, "distractor").reads_category  # its predictor reads the target's category
    assert not make_agent(GanAgent, None, "unheard").reads_category
    results = evaluate(EvalConfig(task="distractor", agent="gan", num_episodes=1), tmp_path / "r.json")
    digest = hashlib.sha256(Path(distractor).read_bytes()).hexdigest()
    assert results["agent"]["checkpoint_shipped"] and results["agent"]["checkpoint_sha256"] == digest
    assert _checkpoint_problem(results["agent"], "distractor") is None  # a re-run would load the same weights
    assert "does not ship" in _checkpoint_problem(results["agent"], "unheard")


def test_the_readmes_compare_examples_run_as_written(monkeypatch):
    # Before the fix --task had no default and both examples failed with "Missing option '--task'".
    repo = Path(__file__).resolve().parents[1]
    examples = [m.group(1).split() for m in re.finditer(r"(?:`|^)savibench (leaderboard compare\s[^`\n]*)",
                                                         (repo / "README.md").read_text(), re.MULTILINE)]
    assert len(examples) >= 2
    monkeypatch.chdir(repo)
    for args in examples:
        result = CliRunner().invoke(cli_app, args)
        assert result.exit_code == 0, (args, result.output, result.exception)
        assert "Success" in result.output and "pts" in result.output


def test_an_empty_leaderboard_says_where_it_looked_and_how_to_look_elsewhere(tmp_path, monkeypatch):
    # Before the fix: "no leaderboard entries for task 'unheard' under leaderboards" (a relative path, no
    # way out named) from show, and "unknown entry on leaderboard 'unheard' 'chen'. Allowed: ." from compare.
    monkeypatch.chdir(tmp_path)
    for args in (["show"], ["compare", "chen", "random"]):
        result = CliRunner().invoke(app, [*args, "--task", "unheard"])
        message = str(result.exception)
        assert isinstance(result.exception, SavibenchError), result.output
        assert str((tmp_path / "leaderboards" / "unheard.json").resolve()) in message and "--root" in message


def test_budgets_say_how_an_agent_was_trained():
    offline = {"budget": {"training_steps": 0, "training_pairs": 20_000, "training_preset": "cpu",
                          "training_epochs": 4}}
    assert boards.budget_text(offline) == "20k offline pairs (cpu preset, weights of epoch 4)"  # not "0 steps"
    staged = {"budget": {"training_steps": 3_000_000, "training_stage_steps": [1_000_000, 2_000_000],
                         "training_preset": "cpu"}}
    assert boards.budget_text(staged) == "3.00M steps (cpu preset, 2 stages: 1.00M + 2.00M)"
    assert boards.budget_text({"budget": {"training_steps": None}}) == "-"


def test_each_committed_boards_table_is_what_its_entries_make():
    root = Path(__file__).resolve().parents[1] / "leaderboards"
    for task in ("heard", "unheard", "distractor", "matrix"):
        board = root / f"{task}.json"
        if board.is_file():
            assert (root / f"{task}.md").read_text() == boards.board_markdown(json.loads(board.read_text())), task
