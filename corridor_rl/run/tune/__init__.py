"""`corridor-rl tune` (docs/tuning.md): config.py composes a search and its space, study.py
runs its trials, output.py writes tune.out's files, search.py does one command."""
