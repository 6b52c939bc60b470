"""Reading a display's picture: its size from the header first, then decoded with the C
libraries' complaints folded into one line."""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

import cv2
import numpy as np

from ..errors import ShowgenError

#: The largest picture decoded (width x height): 25 Mpx (5000 x 5000, ~1.3 GB of edge maps
#: at IMAGE_BYTES_PER_PIXEL) is the most a show laptop should spend on one display; a
#: show's outline needs ~1000 px across (the default show's pictures).
MAX_IMAGE_PIXELS = 25_000_000
#: Peak memory of the formation stage per image pixel (the colour image, grey, five edge
#: maps, gradients): measured 38 B on a 4000 x 4000 picture (625 MB); 50 leaves a margin.
IMAGE_BYTES_PER_PIXEL = 50


def check_image_size(path: Path, where: str) -> int:
    """The picture's pixels from its header, refused over MAX_IMAGE_PIXELS (one line)."""
    w, h = image_size_px(path, where)
    if w < 1 or h < 1 or w * h > MAX_IMAGE_PIXELS:
        raise ShowgenError(
            f"{where}: image {path} is {w} x {h} px ({w * h / 1e6:.1f} Mpx), over the "
            f"{MAX_IMAGE_PIXELS / 1e6:.0f} Mpx showgen decodes; scale it down (about 1000 px "
            "across is plenty for an outline)"
        )
    return w * h


def image_size_px(path: Path, where: str) -> tuple[int, int]:
    """(width, height) from the image file's header alone (nothing decoded), or one line."""
    from PIL import Image

    limit = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None  # the header only: MAX_IMAGE_PIXELS is ours to apply
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(path) as im:
                w, h = im.size
                fmt = im.format
    except Exception as exc:  # PIL raises many kinds on a bad header; each is one line here
        raise ShowgenError(
            f"{where}: image {path} cannot be read as an image ({_one_line(exc)}); "
            "give a PNG or JPEG file"
        ) from None
    finally:
        Image.MAX_IMAGE_PIXELS = limit
    if fmt not in ("PNG", "JPEG", "BMP", "TIFF", "WEBP"):
        raise ShowgenError(
            f"{where}: image {path} is {fmt}, not a picture format showgen reads; "
            "give a PNG or JPEG file"
        )
    return int(w), int(h)


def _one_line(exc: BaseException | str) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 160 else text[:157] + "..."


def _decode_quietly(path: Path) -> tuple[np.ndarray | None, str]:
    """cv2.imread with the C libraries' messages (libpng's "libpng error: ...", libjpeg's
    warnings) caught from file descriptor 2 instead of printed: (image or None, messages)."""
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as cap:
        os.dup2(cap.fileno(), 2)
        try:
            bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        except cv2.error as exc:
            bgr, extra = None, str(exc)
        else:
            extra = ""
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        cap.seek(0)
        said = cap.read(4000).decode("utf-8", "replace")
    return bgr, _one_line(" ".join(x for x in (said, extra) if x.strip()))


def read_image_rgb(path: Path, where: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB, or ShowgenError naming the display and the path.

    The size is read from the header first: a picture over MAX_IMAGE_PIXELS is refused
    before any decoding. A decoder's own complaint (libpng's) is folded into the one line."""
    try:
        ok = path.is_file()
    except (OSError, ValueError) as exc:
        raise ShowgenError(
            f"{where}: image {path!s:.200} cannot be opened ({_one_line(exc)})"
        ) from None
    if not ok:
        raise ShowgenError(
            f"{where}: image {path} does not exist or is not a file; fix displays[].image"
        )
    check_image_size(path, where)
    bgr, said = _decode_quietly(path)
    if bgr is None or bgr.size == 0:
        why = f" ({said})" if said else ""
        raise ShowgenError(
            f"{where}: image {path} cannot be decoded{why}; give an intact PNG or JPEG file"
        )
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
