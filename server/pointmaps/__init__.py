"""Pointmap backends: a pair of views in, per view a pointmap in the first view's camera frame and a
confidence out (``stereo``, ``depth``, ``onnx:MODEL.onnx``)."""

from server.pointmaps.base import PairPointmap, PointmapBackend, get_backend

__all__ = ["PairPointmap", "PointmapBackend", "get_backend"]
