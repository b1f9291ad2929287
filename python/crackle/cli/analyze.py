"""``crackle analyze`` and ``crackle compare``: crack-pattern statistics on the command line
(the measuring is :mod:`crackle.analysis.network`)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from crackle.analysis.network import (AnalyzeError, analyze, compare, compare_table, measure, parse_vector,
                                      plot_figure, stats_table, write_json)
from crackle.analysis.image import save_debug
from crackle.cli.app import fail as _fail_line


def fail(msg: str):
    """The CLI's one error line, with the message's whitespace folded (JSON errors span lines)."""
    _fail_line(" ".join(str(msg).split()))




def register(app) -> None:
    """Add `analyze` and `compare` to the Typer app."""
    @app.command("analyze")
    def analyze_cmd(
        source: str = typer.Argument(..., help="output DIR (with cracks.json), a cracks.json, or an image"),
        json_out: Optional[Path] = typer.Option(None, "--json", help="write the statistics to this JSON file"),
        plot_out: Optional[Path] = typer.Option(None, "--plot", help="write a PNG with histograms and the network"),
        axis: Optional[str] = typer.Option(None, "--axis", help="orientation axis x,y,z (default: principal axis)"),
        center: Optional[str] = typer.Option(None, "--center", help="centre x,y,z for radial alignment"),
        invert: Optional[bool] = typer.Option(None, "--invert/--no-invert",
                                              help="images: cracks lighter / darker than the ground (default: detected)"),
        merge: Optional[float] = typer.Option(None, "--merge", help="images: merge junctions closer than PX (default: the crack width)"),
        threshold: Optional[float] = typer.Option(None, "--threshold",
                                                  help="images: grey threshold 0-1 (or 0-255); default Otsu"),
        debug: Optional[Path] = typer.Option(None, "--debug", metavar="DIR",
                                             help="images: write each extraction stage as DIR/NN-stage.png"),
        interior: Optional[float] = typer.Option(None, "--interior", metavar="SPACINGS",
                                                 help="networks: measure only the part this many spacings inside "
                                                      "the outline (junctions, cells, spacing of the interior)"),
    ):
        """Crack-pattern statistics: junction types and angles, segments, cells, orientation, density."""
        from rich.console import Console

        try:
            stages = {} if debug is not None else None
            stats, geom = measure(source, parse_vector(axis, "axis"), parse_vector(center, "center"), invert, merge,
                                  threshold, debug=stages, interior=interior)
            if debug is not None:
                if not stages:
                    raise AnalyzeError("--debug shows an image's extraction stages; the source is not an image")
                save_debug(stages, debug)
            Console().print(stats_table(stats, f"crackle analyze {source}"))
            if json_out is not None:
                write_json(stats, json_out)
            if plot_out is not None:
                if geom is None:
                    raise AnalyzeError("--plot needs a network or an image, not a stored analysis")
                plot_figure(stats, geom, plot_out)
        except AnalyzeError as exc:
            fail(str(exc))
        except typer.Exit:
            raise
        except Exception as exc:  # never a traceback from the CLI
            fail(f"analysing {source} failed: {type(exc).__name__}: {exc}")

    @app.command("compare")
    def compare_cmd(
        a: str = typer.Argument(..., help="first pattern: DIR, cracks.json, image or analysis JSON"),
        b: str = typer.Argument(..., help="second pattern"),
        json_out: Optional[Path] = typer.Option(None, "--json", help="write the comparison to this JSON file"),
        axis: Optional[str] = typer.Option(None, "--axis", help="orientation axis x,y,z for both"),
        invert: Optional[bool] = typer.Option(None, "--invert/--no-invert",
                                              help="images: cracks lighter / darker than the ground (default: detected)"),
        merge: Optional[float] = typer.Option(None, "--merge", help="images: merge junctions closer than PX (default: the crack width)"),
        threshold: Optional[float] = typer.Option(None, "--threshold", help="images: grey threshold"),
    ):
        """Two patterns' (or a pattern's and a photo's) statistics side by side, with differences."""
        from rich.console import Console

        try:
            ax = parse_vector(axis, "axis")
            sa = analyze(a, ax, None, invert, merge, threshold)
            sb = analyze(b, ax, None, invert, merge, threshold)
            cmp = compare(sa, sb)
            Console().print(compare_table(cmp, str(a), str(b)))
            if json_out is not None:
                write_json(dict(cmp, a=sa, b=sb), json_out)
        except AnalyzeError as exc:
            fail(str(exc))
        except typer.Exit:
            raise
        except Exception as exc:
            fail(f"comparing {a} and {b} failed: {type(exc).__name__}: {exc}")
