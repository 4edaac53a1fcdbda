"""Errors raised on bad input data: one line naming the file and what was expected, and the structural
checks every image reader shares (an image that decodes only partly is as bad as one that does not)."""

from __future__ import annotations

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_IEND = b"\x00\x00\x00\x00IEND\xaeB`\x82"  # the zero-length IEND chunk and its CRC: a PNG's last 12 bytes
JPEG_SOI = b"\xff\xd8"
JPEG_EOI = b"\xff\xd9"
#: bytes after a JPEG's end-of-image marker that encoders or cameras may leave (padding)
JPEG_TRAILER_SLACK = 64


class DataError(ValueError):
    """Bad or missing input data. ``str(e)`` is ``"<path>: expected ..., got ..."``."""


def truncated_image(data: bytes) -> str | None:
    """Why the bytes of a PNG or JPEG file are cut short (decoders fill the rest in grey and only warn),
    or None when the file ends as its format requires. Other formats are not judged (None)."""
    head = bytes(data[:8])
    tail = bytes(data[-(len(PNG_IEND) + JPEG_TRAILER_SLACK):])
    if head.startswith(PNG_SIGNATURE) and not tail.endswith(PNG_IEND):
        return "a PNG without its IEND chunk (truncated)"
    if head.startswith(JPEG_SOI) and JPEG_EOI not in tail:
        return "a JPEG without its end-of-image marker (truncated)"
    return None
