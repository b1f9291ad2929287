"""The Typer app of the ``crackle`` command line and its one way to fail: a line
``crackle: error: MESSAGE`` on stderr and exit status 2."""

from __future__ import annotations

import functools
from typing import Annotated

import typer

from crackle.base.errors import CrackleError
from crackle.base.version import __version__

app = typer.Typer(
    name="crackle",
    help="Surface crack patterns on triangle meshes (Iben 2007, Generating Surface Crack Patterns).",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
)


def fail(message: str, code: int = 2):
    typer.echo(f"crackle: error: {message}", err=True)
    raise typer.Exit(code)


def clean_errors(fn):
    """Turns expected errors (bad input, core errors, I/O) into one line on stderr + exit 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except typer.Exit:
            raise
        except (CrackleError, ValueError, RuntimeError) as exc:
            fail(str(exc))
        except OSError as exc:
            where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
            fail(f"{exc.strerror or exc}{where}")
        except KeyboardInterrupt:
            fail("interrupted", 130)

    return wrapper


@app.callback(invoke_without_command=True)
def _root(version: Annotated[bool, typer.Option("--version", help="Print the version and exit.")] = False):
    if version:
        typer.echo(f"crackle {__version__}")
        raise typer.Exit(0)
