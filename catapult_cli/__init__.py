"""Command-line interface: ``catapult``."""
