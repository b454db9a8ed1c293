# Evaluate before training and after every `every` rounds (SPEC.md section 4).
every: 5
episodes: 5
noise: 0.05
