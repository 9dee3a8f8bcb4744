"""8-bit RGB image files (PNG, JPEG): read, write and a header-only size probe.

Images in omnivo are ``(H, W, 3) uint8`` arrays in RGB order.  Grey files are expanded to RGB;
an RGBA file is accepted only when its alpha is fully opaque.  16-bit files are refused: the
sequence format is 8-bit.
"""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np

from omnivo.errors import InputError, SequenceError

IMAGE_SUFFIXES: tuple[str, ...] = (".png", ".jpg", ".jpeg")
"""File name endings (lower case) that the sequence reader takes as images."""

PNG_COMPRESSION = 3
"""zlib level for written PNGs; fixed so that identical arrays give identical bytes."""

JPEG_QUALITY = 95
"""Quality of written JPEGs (only when a caller asks for a .jpg name)."""

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_IEND = b"IEND\xaeB`\x82"  # IEND chunk type + its fixed CRC: the last 8 bytes of a PNG
_JPEG_SOI = b"\xff\xd8"
_JPEG_EOI = b"\xff\xd9"
# Start-of-frame markers that carry the image size (all SOFn except DHT C4, JPG C8, DAC CC).
_JPEG_SOF = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})
# Markers without a length field: TEM, RST0-7, SOI.
_JPEG_NO_LENGTH = frozenset({0x01, 0xD0, 0xD1, 0xD2, 0xD3, 0xD4, 0xD5, 0xD6, 0xD7, 0xD8})
_OPAQUE = 255
_PNG_DEPTH_AT, _PNG_COLOUR_AT = 24, 25
"""Byte offsets of the bit depth and colour type in a PNG (signature, IHDR length and type, size)."""
_PNG_RGB8 = (8, 2)
"""Bit depth and colour type of an 8-bit RGB PNG without alpha (what omnivo writes)."""


def image_size(path: str | Path) -> tuple[int, int]:
    """``(width, height)`` of a PNG or JPEG file from its header, without decoding the pixels.

    Raises SequenceError naming the file when it is missing or not a readable PNG/JPEG header.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(len(_PNG_SIGNATURE))
            if head == _PNG_SIGNATURE:
                return _png_size(f, path)
            if head[:2] == _JPEG_SOI:
                f.seek(len(_JPEG_SOI))
                return _jpeg_size(f, path)
    except OSError as e:
        raise SequenceError(f"{path}: cannot read image ({e.strerror or e})") from e
    raise SequenceError(f"{path}: not a PNG or JPEG file")


def _png_size(f, path: Path) -> tuple[int, int]:
    chunk = f.read(16)  # length (4) + "IHDR" (4) + width (4) + height (4)
    if len(chunk) < 16 or chunk[4:8] != b"IHDR":
        raise SequenceError(f"{path}: truncated or corrupt PNG header")
    width, height = struct.unpack(">II", chunk[8:16])
    return width, height


def _jpeg_size(f, path: Path) -> tuple[int, int]:
    while True:
        byte = f.read(1)
        if not byte:
            break
        if byte != b"\xff":
            continue  # entropy-coded data between markers
        marker = f.read(1)
        while marker == b"\xff":  # fill bytes
            marker = f.read(1)
        if not marker:
            break
        code = marker[0]
        if code == 0x00 or code in _JPEG_NO_LENGTH:
            continue
        raw_len = f.read(2)
        if len(raw_len) < 2:
            break
        (seg_len,) = struct.unpack(">H", raw_len)
        if code in _JPEG_SOF:
            payload = f.read(5)  # precision (1) + height (2) + width (2)
            if len(payload) < 5:
                break
            height, width = struct.unpack(">HH", payload[1:5])
            return width, height
        f.seek(seg_len - 2, 1)
    raise SequenceError(f"{path}: truncated or corrupt JPEG (no frame header found)")


def _check_complete(data: bytes, path: Path) -> None:
    """Refuse files cut short (a decoder may return a partly grey image for them)."""
    if data.startswith(_PNG_SIGNATURE):
        complete = data.endswith(_PNG_IEND)
    elif data.startswith(_JPEG_SOI):
        complete = data.rstrip(b"\x00").endswith(_JPEG_EOI)
    else:
        raise SequenceError(f"{path}: not a PNG or JPEG file")
    if not complete:
        raise SequenceError(f"{path}: truncated image file (no end marker)")


def _read_complete(path: Path, what: str) -> bytes:
    """The bytes of a complete PNG/JPEG file; SequenceError naming the file and ``what`` it is for a
    missing or truncated one."""
    try:
        data = path.read_bytes()
    except OSError as e:
        raise SequenceError(f"{path}: cannot read {what} ({e.strerror or e})") from e
    _check_complete(data, path)
    return data


def _imdecode(data: bytes, path: Path, what: str, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags)
    if img is None:
        raise SequenceError(f"{path}: corrupt {what} (decoder failed)")
    return img


def _decode(path: Path, what: str) -> np.ndarray:
    """The decoded PNG/JPEG file (any depth and channels); SequenceError naming the file and ``what``
    it is for a missing, truncated or corrupt file."""
    return _imdecode(_read_complete(path, what), path, what)


def read_rgb(path: str | Path) -> np.ndarray:
    """Read an 8-bit PNG/JPEG file → ``(H, W, 3) uint8`` RGB.

    Grey is expanded to RGB; RGBA is accepted only when the alpha channel is fully opaque.
    Raises SequenceError naming the file for a missing, truncated, corrupt or 16-bit image.
    """
    path = Path(path)
    data = _read_complete(path, "image")
    if data.startswith(_PNG_SIGNATURE) and (data[_PNG_DEPTH_AT], data[_PNG_COLOUR_AT]) == _PNG_RGB8:
        return _imdecode(data, path, "image", cv2.IMREAD_COLOR_RGB)  # straight to RGB: no channel swap after
    img = _imdecode(data, path, "image")
    if img.dtype != np.uint8:
        raise SequenceError(f"{path}: {img.dtype.itemsize * 8}-bit image; omnivo reads 8-bit images only")
    return _to_rgb(img, path)


def _to_rgb(img: np.ndarray, path: Path) -> np.ndarray:
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    channels = img.shape[2]
    if channels == 1:
        return cv2.cvtColor(img[:, :, 0], cv2.COLOR_GRAY2RGB)
    if channels == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    if channels == 4:
        if not np.all(img[:, :, 3] == _OPAQUE):
            raise SequenceError(f"{path}: image has a transparent alpha channel; save it as RGB")
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    raise SequenceError(f"{path}: unsupported number of channels ({channels})")


def write_rgb(path: str | Path, img: np.ndarray, jpeg_quality: int = JPEG_QUALITY) -> None:
    """Write ``img`` ((H, W, 3) RGB or (H, W) grey, uint8) as PNG (or JPEG for a .jpg/.jpeg name,
    at ``jpeg_quality``).

    The output bytes depend only on the pixels and ``jpeg_quality`` (fixed compression settings).
    Raises InputError for a wrong dtype/shape or an unknown file ending.
    """
    path = Path(path)
    img = np.asarray(img)
    if img.dtype != np.uint8:
        raise InputError(f"{path}: image to write must be uint8, got {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    elif img.ndim != 2:
        raise InputError(f"{path}: image to write must be (H, W, 3) RGB or (H, W) grey, got shape {img.shape}")
    suffix = path.suffix.lower()
    if suffix == ".png":
        params = [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION]
    elif suffix in (".jpg", ".jpeg"):
        params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)]
    else:
        raise InputError(f"{path}: image file name must end in .png, .jpg or .jpeg")
    ok, buf = cv2.imencode(suffix, img, params)
    if not ok:
        raise InputError(f"{path}: image encoding failed")
    try:
        path.write_bytes(buf.tobytes())
    except OSError as e:
        raise InputError(f"{path}: cannot write image ({e.strerror or e})") from e


MASK_VALID = 255
"""Value written for a valid pixel of a mask (0 = ignore); any non-zero value reads as valid."""


def read_mask(path: str | Path) -> np.ndarray:
    """Read an 8-bit single-channel mask PNG (0 = ignore, anything else = valid) → (H, W) bool valid.

    Raises SequenceError naming the file for an unreadable, 16-bit or colour mask."""
    path = Path(path)
    img = _decode(path, "mask")
    if img.dtype != np.uint8 or img.ndim != 2:
        what = f"{img.dtype.itemsize * 8}-bit" if img.dtype != np.uint8 else f"{img.shape[2]}-channel"
        raise SequenceError(f"{path}: mask is a {what} image; a mask is 8-bit grey (0 = ignore, else valid)")
    return img > 0


def write_mask(path: str | Path, valid: np.ndarray) -> None:
    """Write a (H, W) bool mask (True = valid) as an 8-bit PNG: 0 = ignore, 255 = valid."""
    write_rgb(path, np.where(np.asarray(valid, dtype=bool), MASK_VALID, 0).astype(np.uint8))
