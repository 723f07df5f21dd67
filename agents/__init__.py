"""Aiming the catapults: classical inverse solvers and reinforcement-learning agents."""
