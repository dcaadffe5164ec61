"""``python -m roadsurface.cli``: the same as the ``roadsurface`` command."""

from . import main

main()
