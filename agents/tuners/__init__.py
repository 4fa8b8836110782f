"""The tuners: one protocol, the trial budget, the paper's heuristic, grid search,
Optuna, the RL agents, the referee and the env presets."""
