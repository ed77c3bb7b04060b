"""``python -m harness.cli``: the ``pmarm`` command."""
from harness.cli import main

main()
