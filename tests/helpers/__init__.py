"""What several tests share: reference dynamics, spatial robots, the NumPy step, randoms."""
