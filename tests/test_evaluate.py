"""Evaluation: plugins (external and broken), determinism, resume, sharding, oracle bound, bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from savibench import evaluate as evaluate_module
from savibench.agents import find_agents, get_plugin, load_agent
from savibench.errors import SavibenchError
from savibench.evaluate import EvalConfig, evaluate
from savibench.results import load_results

EPISODES = 12


def _strip_timing(results: dict) -> dict:
    return {k: v for k, v in results.items() if k not in ("date", "wall_seconds")}


def test_random_is_deterministic_and_round_trips(tmp_path):
    config = EvalConfig(task="unheard", agent="random", num_episodes=EPISODES, perfect_stopping=True, num_envs=4)
    a = evaluate(config, tmp_path / "a.json")
    b = evaluate(EvalConfig(**{**vars(config), "num_envs": 3}), tmp_path / "b.json")
    assert _strip_timing(a) == _strip_timing(b)  # batching does not change anything
    assert _strip_timing(load_results(tmp_path / "a.json")) == _strip_timing(a)
    assert a["perfect_stopping"] and "on_view_point" in a["privileged_keys"]
    assert len(a["episodes"]) == EPISODES and a["complete"]


def test_oracle_is_the_upper_bound(tmp_path):
    r = evaluate(EvalConfig(task="unheard", agent="oracle", num_episodes=EPISODES), tmp_path / "o.json")
    assert r["aggregate"]["success"]["mean"] == 1.0 and r["aggregate"]["spl"]["mean"] == 1.0
    assert r["privileged_keys"] == ["oracle_action"]


def interrupted_after(count: int, config: EvalConfig, out) -> list[str]:
    """Evaluate to ``out`` and press Ctrl-C once ``count`` episodes have finished; their ids."""
    seen = []

    def interrupt(record):
        seen.append(record["episode_id"])
        if len(seen) == count:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        evaluate(config, out, on_progress=interrupt)
    return seen


def test_interrupted_evaluation_resumes_to_the_same_results(tmp_path, monkeypatch):
    config = EvalConfig(task="unheard", agent="random", num_episodes=EPISODES, perfect_stopping=True, num_envs=2)
    full = evaluate(config, tmp_path / "full.json")
    monkeypatch.setattr(evaluate_module, "_SAVE_EVERY_SECONDS", 0.0)
    out = tmp_path / "partial.json"
    interrupted_after(5, config, out)
    partial = load_results(out)
    assert not partial["complete"] and 0 < len(partial["episodes"]) < EPISODES
    resumed = evaluate(config, out)
    assert resumed["episodes"] == full["episodes"]
    assert resumed["aggregate"] == full["aggregate"]


def test_two_rank_torchrun_equals_single_process(tmp_path):
    single = evaluate(EvalConfig(task="unheard", agent="random", num_episodes=8, perfect_stopping=True),
                      tmp_path / "single.json")
    out = tmp_path / "ranks.json"
    env = {**os.environ, "SAVIBENCH_NO_PROGRESS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_port=29517",
           "-m", "savibench", "eval", "--distributed", "--agent", "random", "--task", "unheard", "--episodes", "8",
           "--perfect-stopping", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    merged = load_results(out)
    assert merged["episodes"] == single["episodes"]
    assert merged["aggregate"] == single["aggregate"]


def _write_plugin(root: Path, dist: str, module: str, body: str, entry: str) -> Path:
    pkg = root / dist
    (pkg / module).mkdir(parents=True)
    (pkg / module / "__init__.py").write_text(textwrap.dedent(body))
    (pkg / "pyproject.toml").write_text(textwrap.dedent(f"""
        [build-system]
        requires = ["setuptools>=68"]
        build-backend = "setuptools.build_meta"
        [project]
        name = "{dist}"
        version = "0.3.0"
        [project.entry-points."savibench.agents"]
        {entry} = "{module}:Agent"
        [tool.setuptools]
        packages = ["{module}"]
        """))
    return pkg


GOOD = """
    import numpy as np

    class Agent:
        name = "always-left"
        version = "0.3"
        observation_keys = ()
        privileged_keys = ()

        def __init__(self, checkpoint=None):
            pass

        def begin_episode(self, env_index, seed):
            pass

        def act(self, env_indices, observations, privileged):
            return np.full(len(env_indices), 2)
    """


@pytest.fixture(scope="module")
def installed_plugins(tmp_path_factory):
    root = tmp_path_factory.mktemp("plugins")
    target = root / "site"
    pkgs = [_write_plugin(root, "left-agent", "left_agent", GOOD, "always-left"),
            _write_plugin(root, "broken-import", "broken_import", "import does_not_exist\n", "broken-import"),
            _write_plugin(root, "no-act", "no_act", "class Agent:\n    name = 'x'\n", "no-act")]
    for pkg in pkgs:
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                        "--target", str(target), str(pkg)], check=True, capture_output=True, timeout=300)
    sys.path.insert(0, str(target))
    yield target
    sys.path.remove(str(target))


def test_external_and_broken_plugins(installed_plugins, tmp_path):
    plugins = find_agents()
    assert {"always-left", "broken-import", "no-act", "random", "oracle"} <= set(plugins)
    assert plugins["always-left"].distribution == "left-agent"
    with pytest.raises(SavibenchError, match="failed to load agent broken-import from broken-import: "
                                             "ModuleNotFoundError"):
        get_plugin("broken-import").load()
    with pytest.raises(SavibenchError, match="missing version, observation_keys, privileged_keys, begin_episode, act"):
        get_plugin("no-act").load()
    results = evaluate(EvalConfig(task="unheard", agent="always-left", num_episodes=3), tmp_path / "l.json")
    assert results["agent"]["distribution"] == "left-agent"
    assert all(set(e["actions"]) == {2} and len(e["actions"]) == 500 for e in results["episodes"])
    listing = subprocess.run([sys.executable, "-m", "savibench", "agents", "list"], capture_output=True, text=True,
                             env={**os.environ, "PYTHONPATH": str(installed_plugins), "COLUMNS": "200"})
    assert listing.returncode == 0
    assert "always-left" in listing.stdout and "random" in listing.stdout
    assert "failed to load agent broken-import from broken-import" in listing.stdout


class _Listener:
    """An agent that walks forward and keeps every spectrogram it is given."""

    name, version = "listener", "0"
    observation_keys, privileged_keys = ("spectrogram",), ()

    def __init__(self):
        self.heard = []

    def begin_episode(self, env_index, seed):
        pass

    def act(self, env_indices, observations, privileged):
        self.heard.append(observations["spectrogram"].copy())
        return [1] * len(env_indices)


def test_an_ablated_observation_reaches_the_agent_as_zeros_and_stays_off_leaderboards(tmp_path):
    from savibench.envs.runtime import TaskRuntime
    from savibench.leaderboard import submit

    runtime = TaskRuntime("unheard", episode_count=EPISODES)
    for ablated, silent in (((), False), (("spectrogram",), True)):
        agent = _Listener()
        evaluate_module.run_episodes(agent, runtime, runtime.episodes[:1], 0, False, 1, lambda r: None, ablated)
        assert all(not heard.any() for heard in agent.heard) == silent
    with pytest.raises(SavibenchError, match="cannot ablate 'spectrogram': agent 'random' does not read it"):
        evaluate(EvalConfig(task="unheard", agent="random", num_episodes=1, ablated=("spectrogram",)))
    config = EvalConfig(task="unheard", agent="chen", num_episodes=2, ablated=("spectrogram",))
    results = evaluate(config, tmp_path / "deaf.json")
    assert results["ablated_observations"] == ["spectrogram"]
    with pytest.raises(SavibenchError, match="holds results of a different evaluation"):
        evaluate(EvalConfig(task="unheard", agent="chen", num_episodes=2), tmp_path / "deaf.json")
    with pytest.raises(SavibenchError, match="is an ablation"):
        submit(tmp_path / "deaf.json", root=tmp_path / "boards", verify=False)


def test_bad_input(tmp_path):
    with pytest.raises(SavibenchError, match="Did you mean 'random'"):
        load_agent("randon")
    bad = tmp_path / "old.json"
    bad.write_text(json.dumps({"schema_version": 0}))
    with pytest.raises(SavibenchError, match="schema_version"):
        load_results(bad)


@pytest.mark.parametrize("args, message", [
    (["eval", "--agent", "nobody"], "unknown agent 'nobody'"),
    (["eval", "--agent", "random", "--task", "nope"], "unknown task 'nope'"),
    (["scenes", "show", "cpu-test-99"], "out of range"),
    (["eval", "--agent", "objectgoal", "--episodes", "1"], "has no STOP of its own"),  # 0 % Success otherwise
])
def test_cli_errors_are_one_line(args, message):
    proc = subprocess.run([sys.executable, "-m", "savibench", *args], capture_output=True, text=True,
                          env={**os.environ, "COLUMNS": "300"})
    assert proc.returncode == 2
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_ctrl_c_in_a_command_says_that_finished_work_is_kept(monkeypatch, capsys):
    import savibench.bench.env_bench as env_bench
    from savibench.cli import main

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(env_bench, "run_env_bench", interrupted)
    monkeypatch.setattr(sys, "argv", ["savibench", "bench", "env"])
    with pytest.raises(SystemExit) as exit_info:
        main()
    assert exit_info.value.code == 130
    assert "interrupted; finished work is kept" in capsys.readouterr().err


class _Declaring:
    """A plugin's agent class with settable privileged keys and actions."""

    name, version = "peeker", "0"
    observation_keys, privileged_keys = (), ("goal_distance",)
    action = 1

    def __init__(self, checkpoint=None):
        pass

    def begin_episode(self, env_index, seed):
        pass

    def act(self, env_indices, observations, privileged):
        return [self.action] * len(env_indices)


class _EntryPoint:
    """Stands in for an importlib EntryPoint whose import gives ``cls``."""

    def __init__(self, cls):
        self.cls = cls

    def load(self):
        return self.cls


def test_an_unknown_privileged_key_is_one_line_naming_the_plugin_and_the_key(monkeypatch):
    import savibench.agents as agents

    # Before the fix this was a KeyError traceback from run_episodes, after the first reset.
    plugin = agents.AgentPlugin("peeker", "peeker-dist", "0.1", _EntryPoint(_Declaring))
    monkeypatch.setattr(agents, "find_agents", lambda: {"peeker": plugin})
    with pytest.raises(SavibenchError, match="failed to load agent peeker from peeker-dist: declares privileged key "
                                             "'goal_distance'.*did you mean 'geodesic_distance'"):
        evaluate(EvalConfig(task="unheard", agent="peeker", num_episodes=1))


def test_the_declarable_privileged_keys_are_the_envs():
    from savibench.agents import PRIVILEGED_KEYS
    from savibench.envs.audionav import make_batch
    from savibench.envs.runtime import TaskRuntime

    runtime = TaskRuntime("unheard", episode_count=EPISODES)
    batch = make_batch(runtime, 1, ())
    batch.reset_env(0, runtime.episodes[0])
    assert sorted(batch.info(0)["privileged"]) == sorted(PRIVILEGED_KEYS)


@pytest.mark.parametrize("action", [float("nan"), 7, 1.5])
def test_a_bad_action_names_the_agent_and_the_value(action):
    from savibench.envs.runtime import TaskRuntime

    # Before the fix a NaN reached the env as action -9223372036854775808 (and 1.5 silently became 1).
    agent = _Declaring()
    agent.privileged_keys, agent.action = (), action
    runtime = TaskRuntime("unheard", episode_count=EPISODES)
    with pytest.raises(SavibenchError, match=f"agent 'peeker' returned action {action!r} for env slot 0; act must "
                                             "return integers"):
        evaluate_module.run_episodes(agent, runtime, runtime.episodes[:1], 0, False, 1, lambda r: None)


def test_an_agent_without_weights_refuses_a_checkpoint(tmp_path):
    # Before the fix README.md was accepted and recorded as the random agent's checkpoint.
    with pytest.raises(SavibenchError, match="agent 'random' reads no checkpoint .* leave --checkpoint out"):
        evaluate(EvalConfig(task="unheard", agent="random", checkpoint="README.md", num_episodes=1),
                 tmp_path / "r.json")
    assert not (tmp_path / "r.json").exists()


def test_a_different_evaluation_in_out_names_what_differs_and_overwrite_replaces_it(tmp_path):
    from typer.testing import CliRunner

    from savibench.cli import app

    # Before the fix: "... holds results of a different evaluation; choose another --out or delete it."
    out = tmp_path / "results.json"
    base = ["eval", "--agent", "random", "--perfect-stopping", "--envs", "2", "--out", str(out)]
    assert CliRunner().invoke(app, [*base, "--episodes", "2"]).exit_code == 0
    refused = CliRunner().invoke(app, [*base, "--episodes", "3", "--seed", "4"])
    message = str(refused.exception)
    assert isinstance(refused.exception, SavibenchError) and "\n" not in message
    assert "dataset.episodes_hash: file '" in message and "seed: file 0, this run 4" in message
    assert "choose another --out, or pass --overwrite" in message
    replaced = CliRunner().invoke(app, [*base, "--episodes", "3", "--seed", "4", "--overwrite"])
    assert replaced.exit_code == 0, replaced.output
    assert len(load_results(out)["episodes"]) == 3 and load_results(out)["seed"] == 4


def test_ctrl_c_keeps_every_finished_episode(tmp_path):
    # Before the fix only the last periodic save (every 5 s) reached the disk: here none of the 3.
    config = EvalConfig(task="unheard", agent="random", num_episodes=6, perfect_stopping=True, num_envs=2)
    out = tmp_path / "partial.json"
    seen = interrupted_after(3, config, out)
    partial = load_results(out)
    assert [r["episode_id"] for r in partial["episodes"]] == sorted(seen) and not partial["complete"]
