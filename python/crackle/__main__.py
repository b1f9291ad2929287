"""``python -m crackle`` is the ``crackle`` command."""

from crackle.cli import main

main()
