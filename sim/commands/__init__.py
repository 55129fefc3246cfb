"""Implementations of ``uavtrack`` subcommands that have a module of their own (``sim.cli`` parses and dispatches)."""
