"""The simulator: the corridor as a Gymnasium env, its obstacles and exact shortest paths, the
action module (supplied control, greedy and ε choices, bump avoidance) and pygame rendering.
Nothing here knows about learning."""
