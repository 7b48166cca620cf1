"""Coordinator: identification (SINDYc, DMDc) and MPC."""
