"""`python -m corridor_rl`: the `corridor-rl` command."""

import sys

if __name__ == "__main__":  # not when a tool imports every module (tests/test_structure.py)
    from corridor_rl.cli.main import main

    sys.exit(main())
