# Supplied control for phase1_rounds rounds, then learned control (SPEC.md section 4).
phase1_rounds: 30
phase2_rounds: 50
