"""``python -m crackle`` is the ``crackle`` command."""

from crackle.cli.main import main

main()
