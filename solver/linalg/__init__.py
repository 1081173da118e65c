"""Checked linear algebra: Lyapunov and Riccati solvers, Hurwitz tests."""
