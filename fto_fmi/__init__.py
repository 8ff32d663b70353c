"""fto-fmi: finite-time disturbance observer for robot arms."""

__version__ = "0.1.0"
