"""`corridor-rl tune` (docs/tuning.md): config.py composes a search and its space, study.py
runs one command's study to its trials, output.py writes tune.out's files."""
