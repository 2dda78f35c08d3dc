"""ExploreGS: a camera drone's flight to a 3D Gaussian Splatting model (CLI entry point)."""

__version__ = "0.1.0"
"""The project's version, single source (pyproject.toml reads it): recorded in every config.json and part of every
Prefect cache key, so results of other code are never reused."""
