"""Scenario files (TOML), sweep definitions, assets and their validated loader."""
