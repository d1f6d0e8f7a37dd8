"""Constants and small frame generators shared by the io tests."""

from __future__ import annotations

import numpy as np

N_FRAMES = 7
HEIGHT, WIDTH = 12, 20
TRIGGER = 1_700_000_000.25  # s since 1970 UTC


def random_frames(rng, bits: int, n: int = N_FRAMES, h: int = HEIGHT, w: int = WIDTH):
    dtype = np.uint8 if bits <= 8 else np.uint16
    return rng.integers(0, 1 << bits, size=(n, h, w)).astype(dtype)


# name -> (writer options, significant bits of the values written)
CINE_VARIANTS = {
    "8bit": ({"bit_depth": 8}, 8),
    "16bit-12real": ({"bit_depth": 16, "real_bpp": 12}, 12),
    "16bit-full": ({"bit_depth": 16}, 16),
    "P10": ({"packing": "P10"}, 10),
    "P12L": ({"packing": "P12L"}, 12),
    "8bit-ptr32": ({"bit_depth": 8, "pointer_width": 32}, 8),
    "P10-ptr32": ({"packing": "P10", "pointer_width": 32}, 10),
    "16bit-short-setup": ({"bit_depth": 16, "real_bpp": 12, "setup_length": 0x400}, 12),
    "8bit-oldest-setup": ({"bit_depth": 8, "setup_length": 0x90}, 8),
    "P12L-annotated": ({"packing": "P12L", "annotation_size": 40}, 12),
}
