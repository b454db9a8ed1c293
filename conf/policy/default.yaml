# Learned control in phase two: epsilon-greedy (SPEC.md section 2).
epsilon: 0.1
