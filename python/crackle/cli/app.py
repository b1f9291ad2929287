"""The Typer app of the ``crackle`` command line and its one way to fail: a line
``crackle: error: MESSAGE`` on stderr and exit status 2."""

from __future__ import annotations

import functools
import re
import typing
from pathlib import Path
from typing import Annotated, Any

import typer

from crackle.base.errors import CrackleError
from crackle.base.version import __version__


# --------------------------------------------------------------------------- coercion without pydantic
#
# Typer (0.2x) coerces every parameter's value, given or not, through a pydantic TypeAdapter
# built on first use: a `crackle run` spent ~70 ms of CPU importing pydantic and building eleven
# adapters to pass through strings, paths and Nones. The values crackle's commands take are
# plain (str, bool, int, Path, lists of them), so those are coerced here exactly as the adapters
# do (tests/test_startup.py compares the two on every command's parameters); anything else — a
# constraint, another type, a value not of the plain forms below — goes to Typer's own adapter,
# built then. Installed only where Typer has this design (`typer.core.build_runtime_param`).

_PLAIN_INT = re.compile(r"-?[0-9]{1,30}")
_DELEGATE = object()


def _plain_value(annotation, info, value, param=None, ctx=None):
    """``value`` coerced as Typer's adapter for ``annotation`` (str, bool, int, Path) does, or
    ``_DELEGATE`` where that needs the adapter."""
    if annotation is str:
        return value if type(value) is str else _DELEGATE
    if annotation is bool:
        return value if type(value) is bool else _DELEGATE
    if annotation is int:
        if type(value) is int:
            return value
        if type(value) is str and _PLAIN_INT.fullmatch(value):
            return int(value)
        return _DELEGATE
    if annotation is Path and isinstance(value, (str, Path)):
        from typer._param_types import coerce_cli_path  # pydantic only to turn a str into a Path

        return coerce_cli_path(Path(value), info, path_type=Path, param=param, ctx=ctx)
    return _DELEGATE


def _install_plain_coercion() -> bool:
    """Routes Typer's coercion of plain parameters through :func:`_plain_value`; False where
    this Typer has no such hook (then nothing changes)."""
    try:
        from dataclasses import dataclass

        import typer.core as _tcore
        from typer import _coercion
    except ImportError:  # pragma: no cover - another Typer design
        return False
    build = getattr(_tcore, "build_runtime_param", None)
    base = getattr(_coercion, "RuntimeParam", None)
    if build is None or base is None:  # pragma: no cover - another Typer design
        return False
    if getattr(build, "original", None) is not None:  # installed already (a reload)
        return True

    @dataclass(frozen=True)
    class PlainRuntimeParam(base):
        descriptor: Any = None
        item: Any = None  # a list's item type, None for a single value

        def _coerce_value(self, value, param, ctx):
            if self.item is None:
                out = _plain_value(self.annotation, self.parameter_info, value, param, ctx)
                if out is not _DELEGATE:
                    return out
            elif isinstance(value, (list, tuple)):
                out = [_plain_value(self.item, self.parameter_info, v, param, ctx) for v in value]
                if _DELEGATE not in out:
                    return out
            real = build(self.descriptor)  # Typer's own adapter, for this value and from now on
            param._runtime_param = real
            return real._coerce_value(value, param=param, ctx=ctx)

    def plain_runtime_param(descriptor):
        ann, info = descriptor.annotation, descriptor.parameter_info
        plain = (descriptor.file_annotation is None and info.parser is None and info.path_type is None
                 and info.min is None and info.max is None and not info.clamp)
        if plain and ann in (str, bool, int, Path):
            return PlainRuntimeParam(parameter_info=info, annotation=ann, descriptor=descriptor)
        if plain and descriptor.is_list and typing.get_args(ann) in ((str,), (int,), (Path,)):
            return PlainRuntimeParam(parameter_info=info, annotation=ann, descriptor=descriptor,
                                     item=typing.get_args(ann)[0])
        return build(descriptor)

    plain_runtime_param.original = build
    _tcore.build_runtime_param = plain_runtime_param
    return True


def _try_install() -> bool:
    try:
        return _install_plain_coercion()
    except Exception:  # pragma: no cover - a Typer whose internals moved: its own coercion stays
        return False


PLAIN_COERCION = _try_install()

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
