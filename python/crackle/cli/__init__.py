"""Layer 6: the ``crackle`` command line (one module per command group) and the benchmark."""


def main() -> None:
    """The ``crackle`` console script (pyproject's ``crackle.cli:main``)."""
    from crackle.cli.main import main as _main

    _main()
