"""``python -m tsigl.cli``: the ``tsigl`` command."""

from tsigl.cli import main

main()
