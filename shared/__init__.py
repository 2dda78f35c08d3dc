"""Shared by edge and server: camera model and pose conventions, datasets, images, wire schemas, metrics.

Imports only numpy, cv2 and pyarrow (and the standard library)."""

# The system zlib must be loaded before pycolmap's wheel is: pycolmap loaded first makes every later deflate in
# the process (cv2.imwrite of a PNG, PIL, even Python's zlib.compress) abort with "free(): invalid pointer".
# Every exploregs package imports ``shared``, so importing any of them before pycolmap is enough.
import sys as _sys  # noqa: E402
import zlib  # noqa: E402, F401

if "pycolmap" in _sys.modules:
    import warnings as _warnings

    _warnings.warn("pycolmap was imported before exploregs: writing PNGs may abort the process (zlib clash); "
                   "import exploregs (or zlib) first", RuntimeWarning, stacklevel=2)
