"""Image I/O: float32 RGB in [0, 1], HxWx3 inside the code; uint8 only here, at the files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shared.errors import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def fit_size(width: int, height: int, max_size: int | None) -> tuple[int, int]:
    """Size whose long side is at most ``max_size`` (aspect kept, no upscaling)."""
    if not max_size or max(width, height) <= max_size:
        return width, height
    s = max_size / max(width, height)
    return max(1, round(width * s)), max(1, round(height * s))


def resize(image: np.ndarray, width: int, height: int, nearest: bool = False) -> np.ndarray:
    """Resize to ``width`` x ``height`` (area filter when shrinking, nearest for depth/labels)."""
    import cv2

    if image.shape[1] == width and image.shape[0] == height:
        return image
    interp = cv2.INTER_NEAREST if nearest else (
        cv2.INTER_AREA if width < image.shape[1] else cv2.INTER_LINEAR)
    return cv2.resize(image, (width, height), interpolation=interp)


def check_image(image: np.ndarray, name: str = "image") -> np.ndarray:
    """Validate an RGB image array; uint8 or float in [0, 1] comes back as float32 HxWx3."""
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3:
        raise InputError(f"{name}: expected an HxWx3 RGB image, got shape {a.shape}")
    if a.shape[0] < 2 or a.shape[1] < 2:
        raise InputError(f"{name}: image is too small ({a.shape[1]}x{a.shape[0]})")
    if a.dtype == np.uint8:
        return a.astype(np.float32) / 255.0
    if a.dtype not in (np.float32, np.float64):
        raise InputError(f"{name}: unsupported dtype {a.dtype} (use uint8 or float32 in [0, 1])")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: image contains NaN or infinite values")
    return a.astype(np.float32, copy=False)


def load_image(path: str | Path, max_size: int | None = None) -> np.ndarray:
    """Read an image file as float32 RGB in [0, 1], long side at most ``max_size``."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise InputError(f"image not found: {p}")
    data = np.fromfile(str(p), dtype=np.uint8)
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if bgr is None:
        raise InputError(f"cannot decode image: {p}")
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    w, h = fit_size(rgb.shape[1], rgb.shape[0], max_size)
    return resize(rgb, w, h).astype(np.float32) / 255.0


_PROBLEMS: dict[tuple[str, int, int], str | None] = {}


def image_file_problem(path: str | Path) -> str | None:
    """Why the image file ``path`` cannot be used (missing, empty, not an image, truncated, corrupt), or None.

    Cheap enough to run over every frame before any work: PNG chunk checksums (a truncated or bit-flipped PNG
    fails them), other formats decoded in full (JPEG at 1/8 scale: the whole entropy stream is still read, so a
    truncated one fails). Remembered per path, size and modification time."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return "file not found"
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _PROBLEMS:
        _PROBLEMS[key] = _decode_problem(p, st.st_size)
    return _PROBLEMS[key]


def _decode_problem(p: Path, size: int) -> str | None:
    if not p.is_file():
        return "not a file"
    if size == 0:
        return "empty file"
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(p) as im:
            fmt = im.format
            im.verify()
        if fmt != "PNG":
            with Image.open(p) as im:
                if fmt == "JPEG":
                    im.draft("RGB", (max(1, im.size[0] // 8), max(1, im.size[1] // 8)))
                im.load()
    except UnidentifiedImageError:
        return "not an image file (unknown format)"
    except Exception as e:  # noqa: BLE001 - PIL raises OSError, SyntaxError, ValueError ... for broken files
        msg = str(e) or type(e).__name__
        return f"{'truncated' if 'truncat' in msg.lower() else 'corrupt'}: {msg}"
    return None


def image_size(path: str | Path) -> tuple[int, int]:
    """``(width, height)`` of an image file, reading only what it must."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise InputError(f"image not found: {p}")
    try:
        from PIL import Image  # optional and faster: header only

        with Image.open(p) as im:
            return im.size
    except ImportError:
        pass
    except Exception as e:  # noqa: BLE001 - PIL raises many kinds
        raise InputError(f"cannot decode image: {p} ({e})") from e
    im = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if im is None:
        raise InputError(f"cannot decode image: {p}")
    return im.shape[1], im.shape[0]


def to_uint8(image: np.ndarray) -> np.ndarray:
    return (np.clip(np.asarray(image, dtype=np.float32), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def to_gray_u8(image: np.ndarray) -> np.ndarray:
    """RGB (float in [0, 1] or uint8) to uint8 grayscale."""
    import cv2

    a = image if image.dtype == np.uint8 else to_uint8(image)
    return cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)


def save_image(path: str | Path, image: np.ndarray) -> None:
    """Write float RGB in [0, 1] (or uint8) to a PNG/JPEG file."""
    import cv2

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    a = image if image.dtype == np.uint8 else to_uint8(image)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(p), a):
        raise InputError(f"cannot write image: {p}")


def load_depth(path: str | Path, scale: float = 1000.0, size: tuple[int, int] | None = None) -> np.ndarray:
    """Read a depth map: 16-bit PNG in units of 1/``scale`` metres, or ``.npy`` float metres; 0 = invalid."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise InputError(f"depth not found: {p}")
    if p.suffix == ".npy":
        d = np.load(p).astype(np.float32)
    else:
        raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.ndim != 2:
            raise InputError(f"cannot decode depth image (expected single-channel 16-bit): {p}")
        d = raw.astype(np.float32) / scale
    d[~np.isfinite(d)] = 0.0
    if size is not None:
        d = resize(d, size[0], size[1], nearest=True)
    return d


def save_depth(path: str | Path, depth: np.ndarray, scale: float = 1000.0) -> None:
    """Write float metres as a 16-bit PNG in units of 1/``scale`` m (0 = invalid)."""
    import cv2

    d = np.nan_to_num(np.asarray(depth, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    raw = np.clip(d * scale + 0.5, 0, 65535).astype(np.uint16)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), raw):
        raise InputError(f"cannot write depth: {path}")


def undistort_image_if(image: np.ndarray, camera) -> np.ndarray:
    """Undistort ``image`` when ``camera`` has distortion (see :func:`shared.camera.undistort_image`)."""
    from shared.camera import undistort_image

    return undistort_image(image, camera) if camera.has_distortion else image
