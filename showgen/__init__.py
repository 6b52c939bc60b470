"""showgen: images to a drone light show on stock ArduPilot and PX4."""

__version__ = "0.1.0"
