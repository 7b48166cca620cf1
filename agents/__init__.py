"""Per-ramp agents: local control laws (ALINEA family, queue override)."""
