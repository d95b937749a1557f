"""``python -m gsv``: the ``gsv`` command."""

from .cli import main

main()
