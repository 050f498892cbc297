"""``savibench scenes``: build, list, measure, look at and export the procedural homes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from savibench.errors import SavibenchError
from savibench.sim.presets import PRESETS, SPLIT_SIZES, check_split, get_preset
from savibench.sim.scene import build_scenes, load_scene_by_id, navigation_scene, scene_cache_path, scene_id

app = typer.Typer(help="Build, list, measure, show and export scenes.", no_args_is_help=True)
console = Console()

SPLIT = typer.Option("test", "--split", help="Scene split: train (59), val (11) or test (15).")
PRESET = typer.Option("cpu", "--preset", help=f"Scene preset: {', '.join(PRESETS)}.")


def progress():
    """The progress display of long commands (savibench.progress: plain lines when not on a terminal)."""
    from savibench.progress import progress as shared_progress

    return shared_progress(console)


@app.command()
def build(split: str = SPLIT, preset: str = PRESET,
          limit: int = typer.Option(None, "--limit", help="Build only the first N scenes."),
          workers: int = typer.Option(None, "--workers", help="Processes (default: all cores).")) -> None:
    """Build and cache the scenes of a split (all cores)."""
    check_split(split)
    get_preset(preset)
    total = SPLIT_SIZES[split] if limit is None else min(limit, SPLIT_SIZES[split])
    with progress() as bar:
        task = bar.add_task(f"building {preset} {split} scenes", total=total)
        build_scenes(split, preset, limit, workers, on_done=lambda _: bar.advance(task))
    console.print(f"built {total} {preset} {split} scenes under {scene_cache_path(split, 0, preset).parent}")


@app.command("list")
def list_scenes(split: str = typer.Option(None, "--split", help="Only this split."), preset: str = PRESET) -> None:
    """List scene ids and whether each is built."""
    get_preset(preset)
    splits = [check_split(split)] if split else list(SPLIT_SIZES)
    table = Table("scene", "split", "built")
    for s in splits:
        for i in range(SPLIT_SIZES[s]):
            table.add_row(scene_id(preset, s, i), s, "yes" if scene_cache_path(s, i, preset).exists() else "no")
    console.print(table)


@app.command()
def stats(split: str = SPLIT, preset: str = PRESET,
          limit: int = typer.Option(None, "--limit", help="Only the first N scenes."),
          seed: int = typer.Option(0, "--seed", help="Seed of the random-walk simulation.")) -> None:
    """Measure scenes: nodes, rooms, objects, instances per category, random-walk success."""
    from savibench.sim.stats import scene_statistics

    check_split(split)
    get_preset(preset)
    count = SPLIT_SIZES[split] if limit is None else min(limit, SPLIT_SIZES[split])
    rng = np.random.default_rng(seed)
    rows = []
    with progress() as bar:
        task = bar.add_task(f"measuring {preset} {split}", total=count)
        for i in range(count):
            rows.append(scene_statistics(navigation_scene(split, i, preset), rng))
            bar.advance(task)
    table = Table("scene", "nodes", "rooms", "objects", "categories", "inst/category", "goal has twin",
                  "random walk SR", title=f"{preset} {split}: random walker with perfect stopping, 500 steps")
    for r in rows:
        table.add_row(r["scene_id"], str(r["nodes"]), str(r["rooms"]), str(r["objects"]), str(r["categories"]),
                      f"{r['instances_per_category']:.2f}", f"{r['goal_has_other_instance']:.0%}",
                      f"{r['random_walk_success']:.1%}")
    mean = {k: float(np.nanmean([r[k] for r in rows])) for k in
            ("nodes", "rooms", "objects", "categories", "instances_per_category", "goal_has_other_instance",
             "random_walk_success")}
    table.add_row("mean", f"{mean['nodes']:.0f}", f"{mean['rooms']:.1f}", f"{mean['objects']:.0f}",
                  f"{mean['categories']:.1f}", f"{mean['instances_per_category']:.2f}",
                  f"{mean['goal_has_other_instance']:.0%}", f"{mean['random_walk_success']:.1%}", style="bold")
    console.print(table)


@app.command()
def show(scene: str = typer.Argument(..., help="Scene id, e.g. cpu-test-00."),
         out: Path = typer.Option(Path("out"), "--out", help="Directory for the PNGs."),
         node: int = typer.Option(None, "--node", help="Node for the egocentric views (default: a central one).")
         ) -> None:
    """Write a top-down map PNG and a strip of the four egocentric RGB and depth views at one node."""
    from savibench.figures import save_scene_map, save_view_strip

    s = load_scene_by_id(scene)
    if node is None:
        node = int(np.argmin(s.distances.max(axis=1)))
    if not 0 <= node < s.num_nodes:
        raise SavibenchError(f"node {node} is out of range for {scene}: allowed 0..{s.num_nodes - 1}.")
    out.mkdir(parents=True, exist_ok=True)
    map_path = save_scene_map(s, out / f"{scene}_map.png")
    views_path = save_view_strip(s, node, out / f"{scene}_views_node{node}.png")
    console.print(f"wrote {map_path} and {views_path}")


@app.command()
def export(scene: str = typer.Argument(..., help="Scene id, e.g. cpu-test-00."),
           out: Path = typer.Option(..., "--out", help="Output mesh file (.glb, .ply, .obj).")) -> None:
    """Export a scene's mesh for any 3-D viewer."""
    s = load_scene_by_id(scene)
    out.parent.mkdir(parents=True, exist_ok=True)
    s.mesh.export(out)
    console.print(f"wrote {out} ({len(s.mesh.faces)} triangles)")
