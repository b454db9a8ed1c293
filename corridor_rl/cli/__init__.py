"""The `corridor-rl` command: one module per subcommand, each turning user mistakes into one
line on stderr and exit code 2."""
