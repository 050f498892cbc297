"""Figures: the cumulative success curve, the replayed trajectory, and the PNGs and CLI that draw them."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread
from test_leaderboard import scripted_results, small_task_runtime, two_scene_runtime
from typer.testing import CliRunner

from savibench.cli.plot import app
from savibench.errors import SavibenchError
from savibench.leaderboard import replay_path
from savibench.plots import cumulative_success, plot_silence, plot_trajectory
from savibench.results import load_results, save_results


@pytest.fixture(scope="module")
def runtime():
    return two_scene_runtime()


@pytest.fixture(scope="module")
def results_files(runtime, tmp_path_factory):
    folder = tmp_path_factory.mktemp("results")
    paths = []
    for perfect_stopping in (False, True):
        paths.append(folder / f"scripted-{perfect_stopping}.json")
        save_results(paths[-1], scripted_results(runtime, perfect_stopping=perfect_stopping))
    return paths


def assert_png(path, min_bytes: int = 20_000) -> np.ndarray:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > min_bytes
    image = imread(path)
    assert image[..., :3].std() > 0.05  # not a blank canvas
    return image


def test_cumulative_success_follows_the_paper_definition():
    records = [{"silence_ratio": r, "success": s} for r, s in ((2.5, 1.0), (0.5, 0.0), (1.5, 1.0), (0.8, 1.0))]
    x, y = cumulative_success(records)
    np.testing.assert_array_equal(x, [0.5, 0.8, 1.5, 2.5])
    np.testing.assert_allclose(y, [0.0, 0.25, 0.5, 0.75])  # successes with ratio <= x over all 4 episodes
    with pytest.raises(SavibenchError):
        cumulative_success([])


def test_silence_plot_writes_a_png(tmp_path, results_files):
    out = plot_silence(results_files, tmp_path / "figs" / "silence.png")
    assert_png(out)


def test_a_curve_equal_to_an_earlier_one_is_drawn_dashed_and_named_in_the_legend(tmp_path, results_files,
                                                                                   monkeypatch):
    import savibench.plots as plots

    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, out: figures.append(fig) or out)
    plots.plot_silence([results_files[0], results_files[1], results_files[0]], tmp_path / "silence.png")
    ax = figures[0].axes[0]
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    styles = [line.get_linestyle() for line in ax.get_lines()[:3]]
    assert "same curve as" not in labels[0] and "same curve as" not in labels[1]
    assert labels[2].endswith("; same curve as scripted")
    assert styles[:2] == ["-", "-"] and styles[2] == "--"


def test_an_agent_has_one_colour_in_every_figure(tmp_path, results_files, monkeypatch):
    import matplotlib.colors

    import savibench.plots as plots
    from savibench.figures import agent_color
    from savibench.report.training import run_style

    assert agent_color("random+perfect-stopping") == agent_color("random")  # the same agent, helped to stop
    assert len({agent_color(name) for name in ("savi", "smt", "chen", "avwan", "gan", "objectgoal", "random",
                                               "oracle", "savi/c-only", "savi/l-only", "savi/gru")}) == 11
    assert agent_color("someones-plugin") == agent_color("someones-plugin")  # stable for agents it does not know
    assert run_style({"agent": "savi", "ablation": "c-only", "task": "unheard"})["color"] == agent_color("savi/c-only")
    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, out: figures.append(fig) or out)
    plots.plot_silence(results_files, tmp_path / "silence.png")  # the scripted agent, with and without PS
    colours = [matplotlib.colors.to_hex(line.get_color()) for line in figures[0].axes[0].get_lines()[:2]]
    assert colours == [matplotlib.colors.to_hex(agent_color("scripted"))] * 2


def test_the_silence_plot_says_what_each_curve_was_trained_on_and_where_it_was_made():
    from savibench.plots import _trained_on, results_setup

    assert _trained_on({"training_steps": 2000896, "training_seed": 0}) == "2.00M steps, seed 0"
    offline = {"training_pairs": 20000, "training_steps": 0, "training_seed": 1}
    assert _trained_on(offline) == "20k offline pairs, seed 1"
    assert _trained_on({}) == ""
    run = {"preset": "cpu", "split": "test", "simulator": {"generator_version": "g4", "acoustics_version": "a2"}}
    older = {**run, "simulator": {"generator_version": "g2", "acoustics_version": "a1"}}
    assert results_setup([run]) == "cpu preset, test split, homes g4, acoustics a2"
    assert results_setup([run, older]) == "cpu preset, test split, homes g2/g4, acoustics a1/a2"


def test_replayed_path_ends_where_the_record_says(runtime, results_files):
    for record in load_results(results_files[0])["episodes"]:
        scene, poses = replay_path(runtime, record["episode_id"], record["actions"])
        episode = runtime.episode(record["episode_id"])
        assert poses[0] == (episode.start_node, episode.start_heading)
        assert len(poses) == len(record["actions"]) + 1
        final_distance = scene.distances[poses[-1][0], list(episode.view_points)].min()
        assert final_distance == pytest.approx(record["dtg"])


def test_trajectory_plot_writes_a_png(tmp_path, runtime, results_files):
    records = load_results(results_files[0])["episodes"]
    wandering = next(r for r in records if len(r["actions"]) > runtime.episode(r["episode_id"]).duration)
    out = plot_trajectory(results_files[0], wandering["episode_id"], tmp_path / "trajectory.png", runtime)
    assert_png(out)
    with pytest.raises(SavibenchError, match="not in"):
        plot_trajectory(results_files[0], "cpu-test-09-00000", tmp_path / "missing.png", runtime)


def test_plot_cli(tmp_path):
    small = small_task_runtime()
    path = tmp_path / "small.json"
    save_results(path, scripted_results(small))
    runner = CliRunner()
    silence = runner.invoke(app, ["silence", "--results", str(path), "--results", str(path),
                                  "--out", str(tmp_path / "s.png")])
    assert silence.exit_code == 0, silence.output
    episode = small.episodes[0].episode_id
    trajectory = runner.invoke(app, ["trajectory", "--results", str(path), "--episode", episode,
                                     "--out", str(tmp_path / "t.png")])
    assert trajectory.exit_code == 0, trajectory.output
    assert_png(tmp_path / "s.png")
    assert_png(tmp_path / "t.png")


def test_an_ablations_curve_is_named_by_its_variant_in_the_legend():
    from savibench.plots import _agent_label

    results = {"agent": {"name": "savi", "version": "1.0", "variant": "oracle-descriptor"}, "perfect_stopping": False,
               "task": "unheard", "aggregate": {"success": {"mean": 0.126}}, "episodes": [{}] * 1000, "budget": {}}
    assert _agent_label(results, with_task=False) == "savi/oracle-descriptor 1.0: 12.6% of 1000"
    full = {**results, "agent": {"name": "savi", "version": "1.0"}}
    assert _agent_label(full, with_task=False) == "savi 1.0: 12.6% of 1000"


def test_scene_map_labels_that_would_overlap_are_moved_apart(tmp_path):
    import matplotlib.pyplot as plt

    from savibench.figures import save_figure

    fig, ax = plt.subplots(figsize=(4, 4), dpi=100)
    ax.set_xlim(0, 4)
    ax.set_ylim(0, 4)
    room = ax.text(0.1, 3.9, "living room", va="top", ha="left", fontsize=6)
    labels = [(room, None)] + [(ax.text(2, 2, "chest of drawers", ha="center", va="center", fontsize=4.5), 0.4)
                               for _ in range(4)] + [(ax.text(0.4, 3.85, "sofa", ha="center", va="center"), 0.3)]
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    save_figure(fig, tmp_path / "labels.png", labels=labels)
    renderer = FigureCanvasAgg(fig).get_renderer()
    frame = ax.get_window_extent(renderer)
    boxes = [text.get_window_extent(renderer) for text, _ in labels]
    assert room.get_position() == (0.1, 3.9)  # a room's name stays put
    heights = [text.get_position()[1] for text, _ in labels[1:4]]
    assert heights[0] == 2 and heights[1] > 2 > heights[2]  # the first stays; the next go above, then below
    full_size = [i for i, (text, _) in enumerate(labels) if text.get_fontsize() > 4]
    for i in full_size:  # labels at full size overlap nothing; a label with no free place is drawn smaller
        assert not any(boxes[i].overlaps(boxes[j]) for j in full_size if j != i)
    assert labels[4][0].get_fontsize() < 4.5 and labels[4][0].get_position() == (2, 2)  # no place was free
    sofa = boxes[-1]  # kept inside the axes: below its object, as above it is no room
    assert frame.y0 <= sofa.y0 and sofa.y1 <= frame.y1 and labels[-1][0].get_position()[1] < 3.85
