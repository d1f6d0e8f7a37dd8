"""Numba kernels for packed Phantom pixels and the result file's byte shuffle.  Private: call
them through granpiv.io.cine and granpiv.io.results.

Bit layout (both packings store the most significant bits first, big-endian within a group):

- P10: 4 pixels in 5 bytes, ``b0 b1 b2 b3 b4`` -> ``p0 = b0<<2 | b1>>6``,
  ``p1 = (b1&0x3f)<<4 | b2>>4``, ``p2 = (b2&0x0f)<<6 | b3>>2``, ``p3 = (b3&0x03)<<8 | b4``.
- P12L: 2 pixels in 3 bytes, ``p0 = b0<<4 | b1>>4``, ``p1 = (b1&0x0f)<<8 | b2``.

A pixel count that is not a multiple of the group size is padded with zero bits at the end.
The tests compare every kernel with a slow NumPy reference.
"""

from __future__ import annotations

import numba
import numpy as np

import granpiv._numba  # noqa: F401 - numba's target without scipy.linalg: see there


@numba.njit(cache=True, nogil=True)
def unpack_p10(src, out):  # pragma: no cover - compiled
    """Unpack ``out.size`` 10-bit pixels from the bytes ``src`` into the uint16 array ``out``."""
    n = out.size
    ng = n // 4
    for g in range(ng):
        k = 5 * g
        b0 = np.uint16(src[k])
        b1 = np.uint16(src[k + 1])
        b2 = np.uint16(src[k + 2])
        b3 = np.uint16(src[k + 3])
        b4 = np.uint16(src[k + 4])
        j = 4 * g
        out[j] = (b0 << 2) | (b1 >> 6)
        out[j + 1] = ((b1 & 0x3F) << 4) | (b2 >> 4)
        out[j + 2] = ((b2 & 0x0F) << 6) | (b3 >> 2)
        out[j + 3] = ((b3 & 0x03) << 8) | b4
    # tail: bit-by-bit (rare: only when h*w is not a multiple of 4)
    for j in range(4 * ng, n):
        v = 0
        for b in range(10):
            bit = 10 * j + b
            v = (v << 1) | ((src[bit >> 3] >> (7 - (bit & 7))) & 1)
        out[j] = v


@numba.njit(cache=True, nogil=True)
def unpack_p10_lut(src, out, lut):  # pragma: no cover - compiled
    """As :func:`unpack_p10`, then map every code through ``lut`` (1024 uint16 entries)."""
    unpack_p10(src, out)
    for j in range(out.size):
        out[j] = lut[out[j]]


@numba.njit(cache=True, nogil=True)
def unpack_p12(src, out):  # pragma: no cover - compiled
    """Unpack ``out.size`` 12-bit pixels (P12L) from the bytes ``src`` into uint16 ``out``."""
    n = out.size
    ng = n // 2
    for g in range(ng):
        k = 3 * g
        b0 = np.uint16(src[k])
        b1 = np.uint16(src[k + 1])
        b2 = np.uint16(src[k + 2])
        out[2 * g] = (b0 << 4) | (b1 >> 4)
        out[2 * g + 1] = ((b1 & 0x0F) << 8) | b2
    if n % 2:
        k = 3 * ng
        out[n - 1] = (np.uint16(src[k]) << 4) | (np.uint16(src[k + 1]) >> 4)


@numba.njit(cache=True, nogil=True)
def pack_p10(pix, out):  # pragma: no cover - compiled
    """Pack the uint16 pixels ``pix`` (values < 1024) into ``out`` (ceil(10 n / 8) bytes)."""
    n = pix.size
    ng = n // 4
    for g in range(ng):
        j = 4 * g
        p0 = pix[j]
        p1 = pix[j + 1]
        p2 = pix[j + 2]
        p3 = pix[j + 3]
        k = 5 * g
        out[k] = (p0 >> 2) & 0xFF
        out[k + 1] = ((p0 & 0x03) << 6) | ((p1 >> 4) & 0x3F)
        out[k + 2] = ((p1 & 0x0F) << 4) | ((p2 >> 6) & 0x0F)
        out[k + 3] = ((p2 & 0x3F) << 2) | ((p3 >> 8) & 0x03)
        out[k + 4] = p3 & 0xFF
    for k in range(5 * ng, out.size):
        out[k] = 0
    for j in range(4 * ng, n):
        v = pix[j]
        for b in range(10):
            if (v >> (9 - b)) & 1:
                bit = 10 * j + b
                out[bit >> 3] |= np.uint8(1 << (7 - (bit & 7)))


@numba.njit(cache=True, nogil=True)
def pack_p12(pix, out):  # pragma: no cover - compiled
    """Pack the uint16 pixels ``pix`` (values < 4096) into ``out`` (ceil(12 n / 8) bytes)."""
    n = pix.size
    ng = n // 2
    for g in range(ng):
        p0 = pix[2 * g]
        p1 = pix[2 * g + 1]
        k = 3 * g
        out[k] = (p0 >> 4) & 0xFF
        out[k + 1] = ((p0 & 0x0F) << 4) | ((p1 >> 8) & 0x0F)
        out[k + 2] = p1 & 0xFF
    if n % 2:
        k = 3 * ng
        p0 = pix[n - 1]
        out[k] = (p0 >> 4) & 0xFF
        out[k + 1] = (p0 & 0x0F) << 4


@numba.njit(cache=True, nogil=True)
def shuffle4(src, out):  # pragma: no cover - compiled
    """HDF5's byte shuffle of 4-byte elements: byte ``k`` of element ``i`` of the bytes
    ``src`` goes to ``out[k * n + i]`` (``n`` elements)."""
    n = src.size // 4
    for i in range(n):
        j = 4 * i
        out[i] = src[j]
        out[n + i] = src[j + 1]
        out[2 * n + i] = src[j + 2]
        out[3 * n + i] = src[j + 3]
