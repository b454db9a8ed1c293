"""`python -m corridor_rl`: the `corridor-rl` command."""

import sys

from corridor_rl.cli.main import main

sys.exit(main())
