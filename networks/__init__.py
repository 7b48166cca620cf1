"""Bundled SUMO networks and the scenario registry."""
