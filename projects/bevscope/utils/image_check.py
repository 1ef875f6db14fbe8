"""Cheap integrity checks of encoded JPEG and PNG files.

OpenCV decodes a truncated JPEG without an error (it warns on stderr and
fills the missing rows with grey or black), so a cut-off download would be
trained on silently. The checks here look at the encoded bytes only:

- JPEG (starts with ``FF D8``): it must end with the end-of-image marker
  ``FF D9`` (trailing zero padding allowed). Inside the entropy-coded data
  every ``FF`` byte is followed by ``00`` or a restart marker, so a file cut
  anywhere before its end has no marker at its end.
- PNG (starts with the PNG signature): every chunk must be complete with a
  matching CRC-32, and the last one must be ``IEND``.

Other formats are left to the decoder.
"""
import struct
import zlib
from typing import Optional

JPEG_SOI = b'\xff\xd8'
JPEG_EOI = b'\xff\xd9'
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def _png_defect(buf: bytes) -> Optional[str]:
    """Why a PNG byte string is broken, or None if its chunks are sound."""
    pos, view = len(PNG_SIGNATURE), memoryview(buf)
    while pos < len(buf):
        if pos + 8 > len(buf):
            return f'a truncated PNG (chunk header at byte {pos} cut off)'
        length, = struct.unpack('>I', buf[pos:pos + 4])
        kind = buf[pos + 4:pos + 8].decode('latin-1')
        end = pos + 12 + length
        if end > len(buf):
            return (f'a truncated PNG (chunk {kind} at byte {pos} needs '
                    f'{end} bytes, the file has {len(buf)})')
        crc, = struct.unpack('>I', buf[end - 4:end])
        if zlib.crc32(view[pos + 4:end - 4]) != crc:
            return (f'a corrupt PNG (chunk {kind} at byte {pos} fails its '
                    f'CRC check)')
        if kind == 'IEND':
            return None
        pos = end
    return 'a truncated PNG (no IEND chunk)'


def image_defect(buf: bytes) -> Optional[str]:
    """Say why an encoded image is broken, or None if no defect is seen.

    Args:
        buf (bytes): The file's content.

    Returns:
        str or None: E.g. ``'empty (0 bytes)'`` or ``'a truncated JPEG (no
        end-of-image marker)'``, to follow "image X is"; None when the file
        passes (formats other than JPEG and PNG always pass).
    """
    if len(buf) == 0:
        return 'empty (0 bytes)'
    if buf.startswith(JPEG_SOI):
        if not buf.rstrip(b'\x00').endswith(JPEG_EOI):
            return 'a truncated JPEG (no end-of-image marker FF D9)'
        return None
    if buf.startswith(PNG_SIGNATURE):
        return _png_defect(buf)
    return None


__all__ = ['image_defect']
