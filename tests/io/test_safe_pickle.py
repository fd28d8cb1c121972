"""Restricted loading of dicts saved with ``np.save``: real files load, crafted ones run nothing."""

from __future__ import annotations

import builtins
import os
import pickle

import numpy as np
import pytest
from numpy.lib import format as npy_format

from sdgdepth_cli.core.errors import InputError
from sdgdepth_cli.io.safe_pickle import load_npy_dict


class _Payload:
    """An object whose unpickling calls ``function(argument)``."""

    def __init__(self, function, argument):
        self.function, self.argument = function, argument

    def __reduce__(self):
        return self.function, (self.argument,)


def _object_npy(path, value, protocol=3, rename=None):
    """Write ``value`` as numpy writes an object ``.npy`` (header + pickle of a 0-d object array)."""
    array = np.empty((), dtype=object)
    array[()] = value
    payload = pickle.dumps(array, protocol=protocol)
    for old, new in (rename or {}).items():
        payload = payload.replace(old, new)
    with open(path, "wb") as stream:
        npy_format.write_array_header_1_0(stream, {"descr": "|O", "fortran_order": False, "shape": ()})
        stream.write(payload)


def test_reads_a_dict_saved_by_np_save(tmp_path):
    stored = {"K_rgbL": np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]]), "T_rgbR": np.array([[-299.7], [0.4], [1.0]]),
              "R": np.eye(3, dtype=np.float32), "id": np.int64(7), "f": np.float32(0.5), "name": "rgb", "flags": [True, None],
              "shape": (480, 640), "ids": np.arange(4, dtype=np.int32), "labels": np.array(["left", "right"])}
    np.save(tmp_path / "calib.npy", stored)
    loaded = load_npy_dict(tmp_path / "calib.npy")
    assert set(loaded) == set(stored)
    for key, value in stored.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(loaded[key], value)
            assert loaded[key].dtype == value.dtype
        else:
            assert loaded[key] == value and type(loaded[key]) is type(value)


def test_reads_files_written_by_numpy_1(tmp_path):
    # numpy 1.x pickles its helpers as numpy.core.multiarray.* (protocol 3, text GLOBAL opcodes).
    path = tmp_path / "old.npy"
    _object_npy(path, {"K": np.eye(3), "n": np.float64(2.5)}, rename={b"numpy._core.multiarray": b"numpy.core.multiarray"})
    assert b"numpy.core.multiarray\n_reconstruct" in path.read_bytes()
    loaded = load_npy_dict(path)
    np.testing.assert_array_equal(loaded["K"], np.eye(3))
    assert loaded["n"] == 2.5


@pytest.mark.parametrize("function", [os.system, builtins.eval, builtins.exec])
def test_refuses_a_payload_that_would_run_code(tmp_path, function):
    marker = tmp_path / "pwned"
    code = f"touch {marker}" if function is os.system else f"open({str(marker)!r}, 'w').write('x')"
    path = tmp_path / "calib.npy"
    _object_npy(path, {"K_rgbL": np.eye(3), "T_rgbR": _Payload(function, code)}, protocol=4)
    with pytest.raises(InputError, match=r"refused pickle global (posix|nt|os|builtins)\.(system|eval|exec) ") as caught:
        load_npy_dict(path)
    assert str(caught.value).startswith(f"{path}: ") and "\n" not in str(caught.value)
    assert not marker.exists()
    # The same file through numpy's own loader does run the code: the payload is real.
    np.load(path, allow_pickle=True)
    assert marker.exists()


def test_refuses_np_save_of_an_arbitrary_object(tmp_path):
    np.save(tmp_path / "c.npy", {"when": __import__("datetime").date(2021, 8, 13)})
    with pytest.raises(InputError, match="refused pickle global datetime.date"):
        load_npy_dict(tmp_path / "c.npy")


def test_other_contents_are_reported(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        load_npy_dict(tmp_path / "missing.npy")
    (tmp_path / "text.npy").write_text("K_rgbL: 1 0 0")
    with pytest.raises(InputError, match="not a numpy .npy file"):
        load_npy_dict(tmp_path / "text.npy")
    np.save(tmp_path / "plain.npy", np.eye(3))
    with pytest.raises(InputError, match=r"expected a dict saved with np.save, found a float64 array of shape \(3, 3\)"):
        load_npy_dict(tmp_path / "plain.npy")
    np.save(tmp_path / "list.npy", np.array([[1, 2], "a"], dtype=object))
    with pytest.raises(InputError, match="expected a dict"):
        load_npy_dict(tmp_path / "list.npy")
    _object_npy(tmp_path / "tuple.npy", (1, 2))
    with pytest.raises(InputError, match="expected a dict saved with np.save, found tuple"):
        load_npy_dict(tmp_path / "tuple.npy")
    np.save(tmp_path / "cut.npy", {"K": np.eye(3)})
    data = (tmp_path / "cut.npy").read_bytes()
    (tmp_path / "cut.npy").write_bytes(data[: len(data) - 40])
    with pytest.raises(InputError, match="cannot unpickle the stored dict"):
        load_npy_dict(tmp_path / "cut.npy")
