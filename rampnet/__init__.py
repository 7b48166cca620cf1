"""rampnet: coordinated freeway ramp metering on SUMO, with local agents and an MPC coordinator."""

__version__ = "0.1.0"
