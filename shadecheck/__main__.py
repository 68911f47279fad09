"""``python -m shadecheck``: the command line."""

import sys

from shadecheck.validation.cli.main import main

sys.exit(main())
