"""Catapult scenes: a geometry, a pull, a release and a flight, as one ``launch``."""
