"""Gymnasium environments for the elastic catapults (registered by importing this package)."""
