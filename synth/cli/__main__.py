"""``python -m synth.cli``: the same as the ``synth`` script."""

import sys

from synth.cli import main

sys.exit(main())
