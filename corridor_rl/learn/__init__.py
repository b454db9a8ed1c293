"""The learners and the teachers: HEDGER (the Q-function and its neighbour index), tabular
Q-learning and fixed controllers behind one agent interface, the phase-one teachers and the
demonstration files they can replay. Builds on `sim`; knows nothing of runs or reports."""
