"""Reading uploaded image files safely: sniff the format, read the size from the header,
check the file is complete, and only then decode (decompression-bomb and truncation guard).

Accepted: PNG, TIFF (classic and BigTIFF), BMP, JPEG; 8- or 16-bit; grey, grey+alpha,
colour or colour+alpha. Colour is converted to grey with OpenCV's BT.601 weights and the
bit depth is kept (a 16-bit colour PNG gives a 16-bit grey array).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

FORMATS = ("png", "tiff", "bmp", "jpeg")


class ImageError(ValueError):
    """An upload that is not an image we can measure. ``code`` is the API error code."""

    def __init__(self, code: str, message: str, status: int = 422):
        super().__init__(message)
        self.code = code
        self.message = message
        self.status = status


@dataclass(frozen=True)
class ImageHeader:
    format: str
    width: int
    height: int


def sniff_format(data: bytes) -> str:
    if data.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png"
    if data[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return "tiff"
    if data.startswith(b"BM"):
        return "bmp"
    if data.startswith(b"\xff\xd8\xff"):
        return "jpeg"
    raise ImageError(
        "image_format_unsupported",
        "not a PNG, TIFF, BMP or JPEG file (unrecognised file signature)",
        415,
    )


def _truncated(fmt: str, detail: str) -> ImageError:
    return ImageError("image_unreadable", f"the {fmt.upper()} file is truncated or corrupt: {detail}")


def _png_header(data: bytes) -> ImageHeader:
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise _truncated("png", "no IHDR chunk")
    width, height = struct.unpack(">II", data[16:24])
    # Walk the chunk list: every chunk must fit and the file must end with IEND.
    pos = 8
    seen_iend = False
    while pos + 8 <= len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        ctype = data[pos + 4 : pos + 8]
        end = pos + 12 + length
        if end > len(data):
            raise _truncated("png", f"chunk {ctype!r} runs past the end of the file")
        pos = end
        if ctype == b"IEND":
            seen_iend = True
            break
    if not seen_iend:
        raise _truncated("png", "no IEND chunk")
    return ImageHeader("png", width, height)


_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _jpeg_header(data: bytes) -> ImageHeader:
    pos = 2
    size = None
    n = len(data)
    while pos + 4 <= n:
        if data[pos] != 0xFF:
            raise _truncated("jpeg", f"bad marker at byte {pos}")
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in (0x01,) or 0xD0 <= marker <= 0xD7:
            pos += 2
            continue
        (length,) = struct.unpack(">H", data[pos + 2 : pos + 4])
        if length < 2 or pos + 2 + length > n:
            raise _truncated("jpeg", f"segment at byte {pos} runs past the end")
        if marker in _SOF:
            if length < 7:
                raise _truncated("jpeg", "short SOF segment")
            height, width = struct.unpack(">HH", data[pos + 5 : pos + 9])
            size = (width, height)
        if marker == 0xDA:  # start of scan: entropy-coded data follows
            if size is None:
                raise _truncated("jpeg", "scan before frame header")
            scan_start = pos + 2 + length
            # In entropy-coded data 0xFF is stuffed as FF00, so an EOI marker after the
            # scan start is the real end of the image.
            if data.rfind(b"\xff\xd9", scan_start) < 0:
                raise _truncated("jpeg", "no end-of-image marker")
            width, height = size
            if width == 0 or height == 0:
                raise ImageError("image_unreadable", "JPEG with a zero or deferred size (DNL) is not supported")
            return ImageHeader("jpeg", width, height)
        pos += 2 + length
    raise _truncated("jpeg", "no image data")


def _bmp_header(data: bytes) -> ImageHeader:
    if len(data) < 26:
        raise _truncated("bmp", "header too short")
    (offset,) = struct.unpack("<I", data[10:14])
    (dib_size,) = struct.unpack("<I", data[14:18])
    if dib_size == 12:
        width, height, _planes, bpp = struct.unpack("<HHHH", data[18:26])
        compression = 0
    else:
        if len(data) < 34:
            raise _truncated("bmp", "header too short")
        width, height, _planes, bpp, compression = struct.unpack("<iiHHI", data[18:34])
    height = abs(height)
    if width <= 0 or height == 0:
        raise ImageError("image_unreadable", f"BMP with an invalid size {width}x{height}")
    if compression in (0, 3, 6):  # BI_RGB, BI_BITFIELDS, BI_ALPHABITFIELDS: rows are raw
        stride = ((bpp * width + 31) // 32) * 4
        if offset + stride * height > len(data):
            raise _truncated("bmp", "pixel data shorter than the header says")
    return ImageHeader("bmp", width, height)


_TIFF_TYPES = {1: ("B", 1), 3: ("H", 2), 4: ("I", 4), 16: ("Q", 8)}


def _tiff_header(data: bytes) -> ImageHeader:
    e = "<" if data[:2] == b"II" else ">"
    big = data[2:4] in (b"+\x00", b"\x00+")
    try:
        if big:
            (ifd,) = struct.unpack(e + "Q", data[8:16])
            (count,) = struct.unpack(e + "Q", data[ifd : ifd + 8])
            entry_size, first, value_size = 20, ifd + 8, 8
        else:
            (ifd,) = struct.unpack(e + "I", data[4:8])
            (count,) = struct.unpack(e + "H", data[ifd : ifd + 2])
            entry_size, first, value_size = 12, ifd + 2, 4
    except struct.error:
        raise _truncated("tiff", "first directory lies past the end of the file") from None
    if first + count * entry_size > len(data):
        raise _truncated("tiff", "first directory runs past the end of the file")
    tags: dict[int, list[int]] = {}
    for i in range(count):
        p = first + i * entry_size
        if big:
            tag, typ, n = struct.unpack(e + "HHQ", data[p : p + 12])
            vpos = p + 12
        else:
            tag, typ, n = struct.unpack(e + "HHI", data[p : p + 8])
            vpos = p + 8
        if tag not in (256, 257, 273, 279, 324, 325) or typ not in _TIFF_TYPES:
            continue
        fmt, size = _TIFF_TYPES[typ]
        if n * size > value_size:
            (vpos,) = struct.unpack(e + ("Q" if big else "I"), data[vpos : vpos + value_size])
        if vpos + n * size > len(data):
            raise _truncated("tiff", f"tag {tag} values lie past the end of the file")
        tags[tag] = list(struct.unpack(e + fmt * n, data[vpos : vpos + n * size]))
    if 256 not in tags or 257 not in tags:
        raise ImageError("image_unreadable", "TIFF without ImageWidth/ImageLength")
    width, height = tags[256][0], tags[257][0]
    for off_tag, cnt_tag in ((273, 279), (324, 325)):
        if off_tag in tags and cnt_tag in tags:
            ends = [o + c for o, c in zip(tags[off_tag], tags[cnt_tag], strict=False)]
            if ends and max(ends) > len(data):
                raise _truncated("tiff", "image data shorter than the directory says")
    return ImageHeader("tiff", width, height)


def read_header(data: bytes) -> ImageHeader:
    """Format and size of an image file, from its header only (no decoding)."""
    fmt = sniff_format(data)
    reader = {"png": _png_header, "jpeg": _jpeg_header, "bmp": _bmp_header, "tiff": _tiff_header}
    try:
        return reader[fmt](data)
    except (struct.error, IndexError):
        raise _truncated(fmt, "header cut short") from None


def check_limits(header: ImageHeader, max_pixels: int) -> None:
    pixels = header.width * header.height
    if header.width <= 0 or header.height <= 0:
        raise ImageError("image_unreadable", f"image size {header.width}x{header.height} is invalid")
    if pixels > max_pixels:
        raise ImageError(
            "image_too_large",
            f"image is {header.width}x{header.height} = {pixels} pixels; the limit is "
            f"{max_pixels} (SHEETGAUGE_MAX_PIXELS)",
            413,
        )


@dataclass(frozen=True)
class DecodedImage:
    header: ImageHeader
    grey: np.ndarray  # (H, W) uint8 or uint16
    channels: int  # channels in the file (1, 3 or 4 as OpenCV read it)

    @property
    def bit_depth(self) -> int:
        return 16 if self.grey.dtype == np.uint16 else 8


def decode(data: bytes, max_pixels: int) -> DecodedImage:
    """Validate ``data`` (header, limits, completeness), then decode it to a grey array."""
    import cv2

    header = read_header(data)
    check_limits(header, max_pixels)
    buf = np.frombuffer(data, dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise ImageError("image_unreadable", f"the {header.format.upper()} file could not be decoded")
    if img.dtype not in (np.uint8, np.uint16):
        raise ImageError(
            "image_depth_unsupported",
            f"pixel type {img.dtype} is not supported; send 8- or 16-bit integer images",
        )
    channels = 1 if img.ndim == 2 else img.shape[2]
    if channels == 1:
        grey = img if img.ndim == 2 else img[:, :, 0]
    elif channels == 2:
        grey = img[:, :, 0]
    elif channels == 3:
        grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    elif channels == 4:
        grey = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
    else:
        raise ImageError("image_unreadable", f"{channels}-channel images are not supported")
    if grey.shape != (header.height, header.width):
        raise ImageError(
            "image_unreadable",
            f"decoded size {grey.shape[1]}x{grey.shape[0]} differs from the header's "
            f"{header.width}x{header.height}",
        )
    return DecodedImage(header, np.ascontiguousarray(grey), channels)


def to_display_png(grey: np.ndarray) -> bytes:
    """An 8-bit PNG for display; 16-bit data is scaled so its maximum maps to 255."""
    import cv2

    if grey.dtype == np.uint16:
        top = max(int(grey.max()), 1)
        grey = np.clip(grey.astype(np.float32) * (255.0 / top) + 0.5, 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".png", grey)
    if not ok:  # pragma: no cover - imencode of a valid uint8 array does not fail
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()
