"""Scenario files (TOML): the model, the validating loader and the shipped library."""
