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
    """Measure scenes: nodes, rooms (zones) and areas, doors, wide openings and zone boundaries, openings from
    start to goal, objects, instances per category, random-walk success."""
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
    columns = ("nodes", "rooms", "areas", "doors", "wide_openings", "zone_boundaries", "objects", "categories",
               "instances_per_category", "goal_has_other_instance", "random_walk_success")
    formats = ("{:.0f}", "{:.1f}", "{:.1f}", "{:.1f}", "{:.1f}", "{:.1f}", "{:.0f}", "{:.1f}", "{:.2f}", "{:.0%}",
               "{:.1%}")
    table = Table("scene", "nodes", "rooms", "areas", "doors", "wide", "zone edges", "objects", "categories",
                  "inst/category", "goal has twin", "random walk SR",
                  title=f"{preset} {split}: random walker with perfect stopping, 500 steps")
    for r in rows:
        table.add_row(r["scene_id"], *(f.format(r[c]) for c, f in zip(columns, formats, strict=True)))
    table.add_row("mean", *(f.format(float(np.nanmean([r[c] for r in rows])))
                            for c, f in zip(columns, formats, strict=True)), style="bold")
    console.print(table)
    console.print(_room_table(rows, f"{preset} {split}: rooms by type"))
    crossed = np.concatenate([np.asarray(r["openings_on_path"], dtype=int) for r in rows])
    if len(crossed):
        shares = ", ".join(f"{k}: {np.mean(crossed == k):.0%}" for k in range(5)) + f", 5+: {np.mean(crossed >= 5):.0%}"
        console.print(f"openings (doors + wide openings; zone boundaries within an open area are none) on the "
                      f"shortest path from an episode-like start to the goal, {len(crossed):,} starts: mean "
                      f"{crossed.mean():.2f}; {shares}")
    console.print("rooms: every room and every zone of an open-plan area; areas: the open areas and the rooms behind "
                  "doors, each counted once.", highlight=False)


def _room_table(rows: list[dict], title: str) -> Table:
    """Rooms of each type per home and their floor areas, over the measured scenes."""
    table = Table("room type", "per home", "area mean (m²)", "area range (m²)", title=title)
    types = sorted({t for r in rows for t in r["room_types"]})
    for room_type in types:
        areas = [a for r in rows for a in r["room_areas"].get(room_type, [])]
        table.add_row(room_type.replace("_", " "), f"{len(areas) / len(rows):.1f}", f"{np.mean(areas):.1f}",
                      f"{min(areas)}-{max(areas)}")
    return table


@app.command()
def show(scene: str = typer.Argument(..., help="Scene id, e.g. cpu-test-00."),
         out: Path = typer.Option(Path("out"), "--out", help="Directory for the PNGs."),
         node: int = typer.Option(None, "--node", help="Node for the egocentric views (default: a central one)."),
         ids: bool = typer.Option(False, "--ids", help="Label every object on the map with its id."),
         objects: bool = typer.Option(False, "--objects", help="Also list the objects: id, category, room, "
                                      "position, view points.")) -> None:
    """Write a top-down map PNG and a strip of the four egocentric RGB and depth views at one node."""
    from savibench.figures import save_scene_map, save_view_strip

    s = load_scene_by_id(scene)
    if node is None:
        node = int(np.argmin(s.distances.max(axis=1)))
    if not 0 <= node < s.num_nodes:
        raise SavibenchError(f"node {node} is out of range for {scene}: allowed 0..{s.num_nodes - 1}.")
    out.mkdir(parents=True, exist_ok=True)
    map_path = save_scene_map(s, out / f"{scene}_map.png", ids=ids)
    views_path = save_view_strip(s, node, out / f"{scene}_views_node{node}.png")
    if objects:
        console.print(_object_table(s))
    console.print(f"wrote {map_path} and {views_path}")


def _object_table(s) -> Table:
    """The objects of a scene with the ids episodes and ``sounds listen --object`` use."""
    table = Table("id", "category", "room", "x (m)", "y (m)", "view points", title=f"{s.scene_id}: objects")
    for obj in s.objects:
        room = s.rooms[obj.room]
        table.add_row(str(obj.id), obj.category, f"{room.type.replace('_', ' ')} {room.id}", f"{obj.position[0]:.2f}",
                      f"{obj.position[1]:.2f}", " ".join(map(str, obj.view_points)))
    return table


@app.command()
def export(scene: str = typer.Argument(..., help="Scene id, e.g. cpu-test-00."),
           out: Path = typer.Option(..., "--out", help="Output mesh file (.glb, .ply, .obj).")) -> None:
    """Export a scene's mesh for any 3-D viewer."""
    s = load_scene_by_id(scene)
    out.parent.mkdir(parents=True, exist_ok=True)
    s.mesh.export(out)
    console.print(f"wrote {out} ({len(s.mesh.faces)} triangles)")
