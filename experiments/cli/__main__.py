"""``python -m experiments.cli``: the ``activestereo`` command."""

import sys

from experiments.cli.main import main

sys.exit(main())
