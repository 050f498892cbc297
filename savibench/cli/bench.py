"""``savibench bench``: speed and size benchmarks that print their figures (never timed tests)."""

from __future__ import annotations

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(help="Benchmarks: scene build, audio, env stepping.", no_args_is_help=True)
console = Console()


def _single_thread() -> None:
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    threadpool_limits(1)


@app.command()
def scenes(preset: str = typer.Option("cpu", "--preset", help="Scene preset."),
           count: int = typer.Option(3, "--scenes", help="How many test scenes to build.")) -> None:
    """Median build seconds per scene (geometry, graph, views) and cache MB, on one core."""
    from savibench.bench.scenes_bench import run_scenes_bench
    from savibench.sim.presets import get_preset
    from savibench.sim.render import ray_backend

    get_preset(preset)
    _single_thread()
    with console.status(f"building {count} {preset} scenes from scratch on one core"):
        r = run_scenes_bench(preset, scenes=count)
    table = Table("figure", "median", title=f"scene build, preset {preset}, {count} scenes, ray backend "
                  f"{ray_backend()}, 1 core")
    for key in ("geometry", "graph", "views", "total"):
        table.add_row(f"{key} (s)", f"{r[key]:.2f}")
    table.add_row("cache (MB)", f"{r['cache_mb']:.1f}")
    table.add_row("nodes", f"{r['nodes']:.0f}")
    console.print(table)
