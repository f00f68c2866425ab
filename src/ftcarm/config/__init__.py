"""Scenarios: the TOML readers, scenario data, paths and resolved settings."""
