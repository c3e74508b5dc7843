"""Studies on the in-process runner: the paper's sweeps (study) and the Monte Carlo safety
study on random harbour scenarios (montecarlo)."""
