"""Benchmarks: scripts that print tables of measured speed and accuracy (``python -m benchmarks.NAME``)."""
