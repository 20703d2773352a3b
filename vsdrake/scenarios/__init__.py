"""Scenario and scene schemas and loaders."""
