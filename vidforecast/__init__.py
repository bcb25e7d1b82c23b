"""vidforecast: forecast where a person in a video moves in the next second."""

__version__ = "0.2.0"
