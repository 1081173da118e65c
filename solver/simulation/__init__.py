"""Closed-loop simulation on the averaged, time-periodic and nonlinear models."""
