"""Read a dict saved with ``np.save`` (an object ``.npy``) without running code from the file.

Some datasets ship calibration as ``np.save(path, {"K": array, ...})`` (MS2's ``calib.npy``).
The usual ``np.load(path, allow_pickle=True)`` unpickles the payload with the full pickle
machinery, which calls any importable function the file names (``os.system``, ``eval``...), so
a crafted file would run arbitrary code. Here the ``.npy`` header is read with numpy's own
:mod:`numpy.lib.format` and the pickle payload with an unpickler that resolves only the few
globals a dict of numpy arrays needs (array and scalar reconstruction, ``ndarray``, ``dtype``)
and refuses every other one; dicts, lists, tuples, strings, numbers, booleans and None are
pickle opcodes and need no global.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format

from sdgdepth_cli.core.errors import InputError

# numpy's reconstruction helpers, taken from what numpy itself pickles, so that no private
# module has to be imported; numpy 1.x names them ``numpy.core.multiarray.*``, 2.x
# ``numpy._core.multiarray.*``, and files from either must load under both.
_RECONSTRUCT = np.ndarray((0,)).__reduce__()[0]
_SCALAR = np.float64(0).__reduce__()[0]
ALLOWED_GLOBALS: dict[tuple[str, str], Any] = {
    **{(module, "_reconstruct"): _RECONSTRUCT for module in ("numpy.core.multiarray", "numpy._core.multiarray")},
    **{(module, "scalar"): _SCALAR for module in ("numpy.core.multiarray", "numpy._core.multiarray")},
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
}
_HEADER_READERS = {(1, 0): npy_format.read_array_header_1_0, (2, 0): npy_format.read_array_header_2_0}


class RefusedGlobal(pickle.UnpicklingError):
    """The pickle names a global outside :data:`ALLOWED_GLOBALS`."""


class ArraysOnlyUnpickler(pickle.Unpickler):
    """An unpickler that resolves only :data:`ALLOWED_GLOBALS` and has no persistent ids."""

    def find_class(self, module: str, name: str) -> Any:
        try:
            return ALLOWED_GLOBALS[(module, name)]
        except KeyError:
            raise RefusedGlobal(f"{module}.{name}") from None


def load_npy_dict(path: str | Path) -> dict[str, Any]:
    """The dict stored by ``np.save(path, a_dict)``, unpickled with :class:`ArraysOnlyUnpickler`.

    Raises :class:`InputError` naming ``path`` when the file is missing, is not an ``.npy`` file,
    holds something other than a dict, or names a global the unpickler refuses (nothing the
    file names is called then).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "file not found")
    try:
        with path.open("rb") as stream:
            version = npy_format.read_magic(stream)
            if version not in _HEADER_READERS:
                raise InputError(path, f".npy format version {version[0]}.{version[1]} is not supported (1.0, 2.0)")
            shape, _fortran_order, dtype = _HEADER_READERS[version](stream)
            payload = stream.read()
    except ValueError as exc:
        raise InputError(path, f"not a numpy .npy file ({exc})") from None
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc.strerror or exc})") from None
    if not dtype.hasobject or shape != ():
        raise InputError(path, f"expected a dict saved with np.save, found a {dtype} array of shape {shape}")
    try:
        loaded = ArraysOnlyUnpickler(io.BytesIO(payload)).load()
    except RefusedGlobal as exc:
        raise InputError(path, f"refused pickle global {exc} (only numpy arrays and plain values may be stored)") from None
    except Exception as exc:  # a malformed payload can fail in any of pickle's or numpy's ways
        raise InputError(path, f"cannot unpickle the stored dict ({type(exc).__name__}: {exc})") from None
    value = loaded.item() if isinstance(loaded, np.ndarray) and loaded.shape == () else loaded
    if not isinstance(value, dict):
        raise InputError(path, f"expected a dict saved with np.save, found {type(value).__name__}")
    return value
