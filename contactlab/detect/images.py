"""Reading a photo for the detector: RGB, uint8, H x W x 3, with one clear error when it cannot be read."""

from __future__ import annotations

import os

import numpy as np

from contactlab.errors import ContactLabError


def load_rgb(path: str | os.PathLike) -> np.ndarray:
    """The image at ``path`` as an RGB uint8 array (grey and RGBA images converted)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            return np.ascontiguousarray(np.asarray(image.convert("RGB"), dtype=np.uint8))
    except FileNotFoundError:
        raise ContactLabError("image not found", file=path) from None
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise ContactLabError(f"cannot read the image ({exc})", file=path) from None
