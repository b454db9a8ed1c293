"""`python -m corridor_rl`: the `corridor-rl` command."""

import sys

if __name__ == "__main__":  # not when a tool imports every module (tests/test_structure.py)
    from corridor_rl.cli.main import main

    code = main()
    # Under `python -m`, CPython exits by SIGINT, whatever the code, once a string `exec` (a
    # namedtuple's, scipy's docstrings') ended in a KeyboardInterrupt, even one handled later:
    # run_eval_code_obj sets a flag that Py_RunMain reads at exit. Each string exec resets it
    # first, so this one lets an interrupted command exit 130 as the console script does.
    exec("", {})
    sys.exit(code)
