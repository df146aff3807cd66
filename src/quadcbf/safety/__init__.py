"""Safety filters: collision-cone and distance CBFs, obstacles, and the small QP solvers."""
