"""Reference trajectories: anything with ``duration_s`` and ``sample(t) -> Reference``."""
