"""Shared by edge and server: camera model and pose conventions, datasets, images, wire schemas, metrics.

Imports only numpy, cv2 and pyarrow (and the standard library)."""
