"""Benchmarks: scripts that print tables of measured speed and accuracy.

Run one with ``python -m benchmarks.NAME``.
"""
