"""What every wing shares: one-line config errors (`checks`), the column names, refusal reasons
and final-steps rule of the run files (`schema`), and signals held around compiled calls."""
