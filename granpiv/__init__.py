"""granpiv: mass-weighted PIV and analysis of colliding granular clusters.

Heavy dependencies (numba, cv2, matplotlib, h5py) are imported lazily by the
modules that need them, so ``import granpiv`` and ``granpiv --help`` are fast.
"""

from granpiv._version import __version__
from granpiv.errors import GranpivError

__all__ = ["GranpivError", "__version__"]
