"""``python -m ltsf_jax``: the ``ltsf`` command line."""

import sys

from .interface.cli import console

sys.exit(console())
