"""ExploreGS: a camera drone's flight to a 3D Gaussian Splatting model (CLI entry point)."""

__version__ = "0.1.0"
