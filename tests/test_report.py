"""savibench report: the committed REPORT.md is what the command writes, a file that fails replay is refused,
entries from older homes are kept apart, and the paper's claims get the verdict their interval gives."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_leaderboard import scripted_results, small_task_runtime
from typer.testing import CliRunner

from savibench import leaderboard as boards
from savibench.cli import app
from savibench.errors import SavibenchError
from savibench.metrics import PairedDifference
from savibench.paper import TABLE1_UNHEARD
from savibench.report import build_report, write_report
from savibench.report.claims import HELD, NOT_HELD, NOT_RESOLVED, verdict
from savibench.results import save_results

LEADERBOARDS = Path(__file__).resolve().parents[1] / "leaderboards"


def test_the_committed_report_is_what_savibench_report_writes():
    # fails as soon as a board, results file, run or findings.md changes without `savibench report` being re-run
    # (checked by editing one cell of the committed REPORT.md); replay is left out here: it takes a minute
    expected = (LEADERBOARDS / "REPORT.md").read_text()
    assert build_report(LEADERBOARDS, replay=False).markdown == expected
    findings = (LEADERBOARDS / "findings.md").read_text().rstrip("\n")
    assert findings in expected and expected.index(findings) > expected.index("## The paper's claims")


@pytest.fixture(scope="module")
def small_results() -> dict:
    """A 2-episode results file of a scripted agent (replays in a second)."""
    return scripted_results(small_task_runtime())


def _board(tmp_path: Path, results: dict, agent: str = "scripted") -> Path:
    """A leaderboard folder holding ``results`` as the entry of ``agent`` on unheard."""
    path, root = tmp_path / "results.json", tmp_path / "boards"
    save_results(path, {**results, "agent": {**results["agent"], "name": agent}})
    boards.submit(path, root, verify=False)
    return root


def _tamper_stored_file(root: Path) -> None:
    stored = root / json.loads((root / "unheard.json").read_text())["entries"][0]["results"]
    results = json.loads(stored.read_text())
    results["episodes"][0]["dtg"] += 0.5
    stored.write_text(json.dumps(results))


def test_a_results_file_that_fails_replay_refuses_the_report(tmp_path, small_results):
    root = _board(tmp_path, small_results)
    write_report(root)  # the clean file replays
    assert "| unheard | scripted 1.0 |" in (root / "REPORT.md").read_text()
    (root / "REPORT.md").unlink()
    _tamper_stored_file(root)  # without the replay gate the report would be written from it
    refused = r"replay disagrees with the file in \d+ places?, first .*dtg stored"
    with pytest.raises(SavibenchError, match=refused) as caught:
        write_report(root)
    assert "\n" not in str(caught.value)
    assert not (root / "REPORT.md").exists()


def test_check_exits_1_on_a_stale_report_and_writes_nothing(tmp_path, small_results):
    root = _board(tmp_path, {**small_results, "privileged_keys": []})  # drawn in Fig. 5: not told the goal
    runner = CliRunner()
    assert runner.invoke(app, ["report", "--root", str(root)]).exit_code == 0
    assert (root / "figures" / "silence_unheard.png").is_file()
    assert runner.invoke(app, ["report", "--root", str(root), "--check"]).exit_code == 0
    (root / "REPORT.md").write_text((root / "REPORT.md").read_text() + "edited\n")
    stale = runner.invoke(app, ["report", "--root", str(root), "--check"])
    assert stale.exit_code == 1 and "stale" in stale.output
    assert (root / "REPORT.md").read_text().endswith("edited\n")


def _unheard_table(markdown: str) -> str:
    start = markdown.index("### Unheard sounds")
    return markdown[start:markdown.index("## Table 2", start)]


def test_a_paper_agent_sits_beside_the_papers_row_and_older_homes_are_kept_apart(tmp_path, small_results):
    root = _board(tmp_path, small_results, agent="chen")
    success = boards.format_metric("success", small_results["aggregate"]["success"])
    paper = "| *paper* | " + " | ".join(f"*{v:.1f}*" for v in TABLE1_UNHEARD.rows["Chen et al."])
    table = _unheard_table(build_report(root).markdown)
    assert f"| Chen et al. (AV-Nav) | chen 1.0 | {success} |" in table
    assert table.index(paper) > table.index("| Chen et al. (AV-Nav) |")
    assert "| SAVi | not yet |" in table  # no plan.toml beside these boards to say more
    board = json.loads((root / "unheard.json").read_text())
    board["entries"][0]["generator_version"] = "g1"
    (root / "unheard.json").write_text(json.dumps(board))
    markdown = build_report(root).markdown
    assert "| Chen et al. (AV-Nav) | not yet (an entry made on homes g1 is listed apart) |" in _unheard_table(markdown)
    older = markdown[markdown.index("## Entries made on older homes"):markdown.index("## The paper's claims")]
    assert f"| unheard | chen 1.0 | {success} |" in older and "cpu, g1, -" in older  # its acoustics as recorded


def test_a_runs_results_file_that_an_entry_was_submitted_from_says_so(tmp_path, small_results):
    root = _board(tmp_path, small_results, agent="chen")
    chen = {**small_results, "agent": {**small_results["agent"], "name": "chen"}}
    save_results(root / "runs" / "chen-a" / "results-unheard.json", chen)  # the entry's source
    save_results(root / "runs" / "chen-b" / "results-unheard.json", {**chen, "seed": chen["seed"] + 1})  # another
    section = build_report(root, replay=False).markdown.split("## Results files of the committed runs")[1]
    rows = {line.split(" | ")[0]: line for line in section.splitlines() if line.startswith("| `runs/")}
    assert "| the board's entry; privileged: oracle_action |" in rows["| `runs/chen-a/results-unheard.json`"]
    assert "the board's entry" not in rows["| `runs/chen-b/results-unheard.json`"]


@pytest.mark.parametrize(("low", "high", "expected"), [(0.01, 0.2, HELD), (-0.2, -0.01, NOT_HELD),
                                                       (-0.05, 0.1, NOT_RESOLVED), (0.0, 0.1, NOT_RESOLVED)])
def test_a_claim_is_held_only_when_its_interval_excludes_zero(low, high, expected):
    difference = PairedDifference(mean=(low + high) / 2, ci_low=low, ci_high=high, n_episodes=10, n_scenes=2,
                                  excludes_zero=low > 0 or high < 0)
    assert verdict(difference) == expected


def test_a_matrix_entry_becomes_a_heatmap_beside_the_papers_five_goals(tmp_path, small_results, monkeypatch):
    root = _board(tmp_path, small_results)
    assert "Missing: no results file of the `matrix` task" in build_report(root).markdown
    board = json.loads((root / "unheard.json").read_text())
    (root / "matrix.json").write_text(json.dumps({"task": "matrix", "entries": [{**board["entries"][0],
                                                                                  "task": "matrix"}]}))
    table = np.array([[0.5, 0.1], [np.nan, 0.0]])
    matrix = (["chair", "sink"], ["beeps", "horn"], table)
    monkeypatch.setattr("savibench.matrix.success_matrix", lambda results: matrix)
    write_report(root)
    markdown = (root / "REPORT.md").read_text()
    assert "(figures/matrix_scripted.png)" in markdown and (root / "figures" / "matrix_scripted.png").is_file()
    assert "| Chair | 0.30 | horn (0.10) | 2 |" in markdown and "| Sink | 0.00 | horn (0.00) | 1 |" in markdown
    assert "| Cabinet | no episodes |" in markdown and "| Counter | 0.28 | 0.47 | 0.34 | 0.25 | 0.41 |" in markdown


def test_a_second_report_reads_replay_verdicts_from_the_cache(tmp_path, small_results, monkeypatch):
    root = _board(tmp_path, small_results)
    write_report(root)

    def no_second_replay(results, runtime=None, num_envs=16):
        raise AssertionError("replayed again although the file's verdict is cached")

    monkeypatch.setattr("savibench.report.sources.replay", no_second_replay)
    write_report(root)
    _tamper_stored_file(root)  # another content hash: the cached verdict does not cover it
    with pytest.raises(AssertionError, match="replayed again"):
        write_report(root)


def test_claims_between_entries_that_ran_other_episodes_are_not_comparable(tmp_path, small_results):
    root = _board(tmp_path, small_results, agent="savi")
    board = json.loads((root / "unheard.json").read_text())
    other = {**small_results, "agent": {**small_results["agent"], "name": "chen"},
             "dataset": {**small_results["dataset"], "num_task_episodes": 3, "episodes_hash": "another"}}
    save_results(root / "results" / "unheard" / "chen-other.json", other)
    board["entries"].append({**board["entries"][0], "agent": "chen", "results": "results/unheard/chen-other.json"})
    (root / "unheard.json").write_text(json.dumps(board))
    rows = build_report(root, replay=False).markdown.splitlines()
    against_chen = next(line for line in rows if line.startswith("| SAVi above Chen et al. (AV-Nav) (unheard) |"))
    assert "not comparable (the two entries ran different episodes" in against_chen
    against_random = next(line for line in rows if line.startswith("| SAVi above Random + perfect stopping (unheard)"))
    assert "not yet (no entry: random+perfect-stopping on unheard)" in against_random


def test_a_descriptor_runs_homes_are_the_recorded_ones_else_its_folder_names():
    from savibench.report.sections import homes_of

    assert homes_of("runs/gan-unheard-cpu-g4a2-s0", {"simulator": {"generator_version": "g5"}}) == "g5"
    assert homes_of("runs/gan-unheard-cpu-g4a2-s0/best.pt", {}) == "g4"  # homes g4 with acoustics a2
    assert homes_of("runs/descriptor-category-g3-cpu-s0") == "g3"
    assert homes_of("runs/descriptor-location-cpu-s0") == "not recorded"


def test_a_descriptor_runs_acoustics_are_the_recorded_ones_else_its_folder_names_else_a1_for_older_homes():
    from savibench.report.sections import made_on

    assert made_on("runs/gan-unheard-cpu-g4a2-s0/best.pt") == "homes g4, acoustics a2"
    assert made_on("runs/x-g4a2-s0", {"simulator": {"generator_version": "g5", "acoustics_version": "a3"}}) == \
        "homes g5, acoustics a3"
    assert made_on("runs/descriptor-category-g3-cpu-s0") == "homes g3, acoustics a1"  # before acoustics versions
    assert made_on("runs/descriptor-location-cpu-s0") == "homes not recorded, acoustics not recorded"
    assert made_on("runs/x-s0", {"simulator": {"generator_version": "g3"}}) == "homes g3, acoustics a1"
    assert made_on("runs/gan-unheard-cpu-g4a2-s0", {"simulator": None}) == "homes g4, acoustics a2"


def test_training_curves_show_the_current_homes_rl_runs_and_how_far_each_got(tmp_path, small_results):
    from savibench.reproduce import simulator_tag

    root = _board(tmp_path, small_results)
    tag = simulator_tag()

    def run(name: str, config: dict, records: list[dict], stages: tuple[dict, ...] = ()) -> None:
        folder = root / "runs" / name
        folder.mkdir(parents=True)
        (folder / "run.json").write_text(json.dumps({"stages": list(stages), "config": config}))
        (folder / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))

    train = [{"kind": "train", "update": 1, "steps": 100, "wall_seconds": 1800.0, "update_episodes": 2,
              "success": 0.5, "spl": 0.25, "reward": 1.0},
             {"kind": "val", "update": 1, "steps": 100, "val_success": 0.125, "val_episodes": 8}]
    run(f"chen-unheard-cpu-{tag}-s0", {"agent": "chen", "task": "unheard", "steps": 400}, train)
    run(f"savi-unheard-cpu-{tag}-s0/stage-1", {"agent": "savi", "task": "unheard", "steps": 200}, train)
    ablation = {"agent": "savi", "task": "unheard", "steps": 200, "ablation": "oracle-descriptor"}
    # stage 2 only, from the full model's stage 1: its 100 steps count on from that stage's 200
    run(f"savi-oracle-descriptor-unheard-cpu-{tag}-s0", ablation, train, stages=({"steps": 200, "wall_seconds": 3600},))
    run("chen-unheard-cpu-g1a0-s0", {"agent": "chen", "task": "unheard", "steps": 400}, train)  # older homes
    # stage 2 started from stage 1's best checkpoint (100 steps), before stage 1's last update (200)
    later = [{**record, "update": 2, "steps": 200} for record in train]
    run(f"smt-distractor-cpu-{tag}-s0", {"agent": "smt", "task": "distractor", "steps": 200}, train,
        stages=({"steps": 100},))
    run(f"smt-distractor-cpu-{tag}-s0/stage-1", {"agent": "smt", "task": "distractor", "steps": 200}, train + later)
    (root / "plan.toml").write_text('preset = "cpu"\nbudget = 400\n'
                                    '[[entry]]\nagent = "savi"\ntrain_task = "unheard"\ntasks = ["heard", "unheard"]\n'
                                    '[[entry]]\nagent = "savi"\ntrain_task = "distractor"\ntasks = ["distractor"]\n'
                                    '[[entry]]\nagent = "savi"\nablation = "c-only"\nshares_stage_one = true\n'
                                    'tasks = ["unheard"]\n')
    run(f"gan-unheard-cpu-{tag}-s0", {"agent": "gan", "epochs": 3}, [{"kind": "train", "epoch": 1}])  # offline
    write_report(root)
    markdown = (root / "REPORT.md").read_text()
    assert f"(figures/training_{tag}.png)" in markdown and (root / "figures" / f"training_{tag}.png").is_file()
    # the last validation with its exact binomial interval over its 8 episodes (1 success: 0.3-52.7 %)
    assert (f"| `runs/chen-unheard-cpu-{tag}-s0` | chen | unheard | 100 of 400 | 12.5% [0.3, 52.7] of 8 at 100 steps "
            "| 0.5 h |" in markdown)
    assert f"| `runs/savi-unheard-cpu-{tag}-s0` | savi | unheard | 100 of 200 in stage 1 of 2 |" in markdown
    # both stages' steps and wall time, the shared stage 1's said apart
    assert (f"| `runs/savi-oracle-descriptor-unheard-cpu-{tag}-s0` | savi (oracle-descriptor) | unheard | "
            "300 of 400 over both stages (in stage 2 of 2; stage 1 shared, counted at the 200 steps of the checkpoint "
            "stage 2 started from) | "
            "12.5% [0.3, 52.7] of 8 at 300 steps | "
            "1.5 h (of which stage 1, shared: 1.0 h) |") in markdown
    assert (f"| `runs/smt-distractor-cpu-{tag}-s0` | smt | distractor | 200 of 400 over both stages (in stage 2 of "
            "2; stage 1 counted at the 100 steps of the checkpoint stage 2 started from, of 200 trained) |") in markdown
    assert "g1a0" not in markdown and f"gan-unheard-cpu-{tag}" not in markdown.split("## Training curves")[1]
    # a method without an entry says where the plan beside the boards stands for it, on each task it evaluates
    heard = markdown.split("### Heard sounds")[1].split("### Unheard sounds")[0]
    assert f"| SAVi | not yet (`runs/savi-unheard-cpu-{tag}-s0` is training; the training table says" in heard
    distractor = markdown.split("## Table 2")[1].split("## Table 3")[0]
    assert "| SAVi | not yet (`savibench reproduce --agent savi --task distractor --ablation none` makes it) |" in \
        distractor
    assert "| C_t only (c-only) | not yet (`savibench reproduce --agent savi --task unheard --ablation c-only` makes" \
        in markdown
    assert "| Gan et al. | not yet (not in the reproduction plan) |" in heard


def test_an_ablations_entry_fills_its_table_3_row_and_its_claim(tmp_path, small_results):
    root = _board(tmp_path, small_results, agent="savi")
    board = json.loads((root / "unheard.json").read_text())
    board["entries"].append({**board["entries"][0], "variant": "oracle-descriptor"})  # as submit records an ablation
    (root / "unheard.json").write_text(json.dumps(board))
    rows = build_report(root, replay=False).markdown.splitlines()
    row = next(line for line in rows if line.startswith("| true category and location (oracle-descriptor) |"))
    assert "not yet" not in row and "savi/oracle-descriptor" in row
    assert not any("descriptor (oracle-descriptor) above SAVi (unheard)" in line for line in rows)  # not the paper's
    heard = next(line for line in rows if line.startswith("| SAVi given the true descriptor (oracle-descriptor) above "
                                                         "SAVi (heard: the paper's setting)"))
    assert "| 65.0 vs 24.0 |" in heard and "not yet (no entry: savi/oracle-descriptor on heard" in heard


def test_a_claims_bound_that_rounds_to_zero_keeps_its_sign_and_digits():
    from savibench.report.claims import points

    assert points(0.026) == "+2.6" and points(-0.0004) == "-0.04" and points(0.00004) == "+0.004"
    assert points(0.0) == "0.0"


def _seed_results(seed: int | None, success: float, steps: int = 2_000_000, episodes: int = 1000) -> dict:
    summary = {"mean": success, "ci_low": success, "ci_high": success}
    return {"agent": {"name": "savi", "version": "1.0"}, "task": "unheard", "preset": "cpu", "perfect_stopping": False,
            "simulator": {"generator_version": "g4", "acoustics_version": "a2"}, "episodes": [{}] * episodes,
            "budget": {"training_steps": steps, "training_seed": seed},
            "aggregate": {"success": summary, "spl": {**summary, "mean": success / 2}}}


def test_seeds_of_one_budget_are_shown_each_and_as_mean_and_spread_over_seeds():
    from savibench.report.runs import _seed_table

    found = [_seed_results(0, 0.1), _seed_results(1, 0.2), _seed_results(2, 0.3),
             _seed_results(0, 0.9),  # a second file of seed 0 (e.g. the run's copy of the entry): the first counts
             _seed_results(3, 0.5, steps=1_000_000),  # another budget: a group of one seed, not shown
             _seed_results(4, 0.5, episodes=10),  # other test episodes: not pooled with the 1000-episode seeds
             _seed_results(None, 0.5)]  # no recorded seed
    lines = _seed_table(found)
    rows = [line for line in lines if line.startswith("| savi |")]
    assert rows == ["| savi | unheard | cpu, g4, a2 | 2.00M steps | 0, 1, 2 | 10.0 / 20.0 / 30.0 | 20.0 (sd 10.0) "
                    "| 5.0 / 10.0 / 15.0 | 10.0 (sd 5.0) |"]
    assert _seed_table(found[:1] + found[4:]) == []  # no agent with two seeds of one budget: no table


def test_fig5_leaves_out_agents_told_the_goal_but_draws_savis_oracle_descriptor_ablation():
    from savibench.report.sections import _drawn_in_silence_figure

    assert _drawn_in_silence_figure({"agent": "savi", "privileged_keys": []})
    assert _drawn_in_silence_figure({"agent": "random", "privileged_keys": ["on_view_point"]})
    assert not _drawn_in_silence_figure({"agent": "oracle", "privileged_keys": ["oracle_action"]})
    assert not _drawn_in_silence_figure({"agent": "planner-sounding", "privileged_keys": ["goal_vector", "sound_on"]})
    assert _drawn_in_silence_figure({"agent": "savi", "variant": "oracle-descriptor",
                                     "privileged_keys": ["category", "goal_vector"]})
