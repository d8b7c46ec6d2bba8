"""Surface model files: save/load round trip, atomic writes, and refusal of bad files."""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.core.parts import get_freeform_part
from geo_dmp_ros.core.surface_model import encode
from geo_dmp_ros.core.surface_planner import plan_pass
from geo_dmp_ros.core.craftsman import SURFACE_EXPERIMENT_STYLE, raster_demonstrations
from geo_dmp_ros.io import surface_model_file as smf
from geo_dmp_ros.io.surface_model_file import load_surface_model, save_surface_model

PART = get_freeform_part("curved")


@pytest.fixture(scope="module")
def model():
    demos = raster_demonstrations(PART, np.random.default_rng(5),
                                  SURFACE_EXPERIMENT_STYLE.replace(repeats=1, rate=40.0, pass_spacing=0.025))
    return encode(demos)


def _ends():
    c = PART.center
    return PART.point(c[0] - 0.1, c[1] - 0.05), PART.point(c[0] + 0.1, c[1] + 0.07)


def test_round_trip_gives_the_same_plans(model, tmp_path: Path) -> None:
    path = save_surface_model(tmp_path / "sub" / "part.gsm", model)
    loaded = load_surface_model(path)
    a, b = _ends()
    r1, r2 = plan_pass(model, a, b), plan_pass(loaded, a, b)
    np.testing.assert_array_equal(r1.p, r2.p)
    np.testing.assert_array_equal(r1.q, r2.q)
    np.testing.assert_array_equal(r1.fn, r2.fn)
    assert loaded.info == json.loads(json.dumps(model.info))
    np.testing.assert_array_equal(loaded.frame.axes, model.frame.axes)
    # Atomic write: nothing but the model is left in the folder.
    assert [p.name for p in path.parent.iterdir()] == ["part.gsm"]


def test_overwrite_replaces_the_file_in_one_step(model, tmp_path: Path) -> None:
    path = tmp_path / "m.gsm"
    path.write_bytes(b"old contents")
    save_surface_model(path, model)
    assert load_surface_model(path).info["points"] == model.info["points"]


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no such surface model"):
        load_surface_model(tmp_path / "nope.gsm")


def test_truncated_and_garbage_files_are_refused(model, tmp_path: Path) -> None:
    path = save_surface_model(tmp_path / "m.gsm", model)
    data = path.read_bytes()
    cut = tmp_path / "cut.gsm"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="corrupt"):
        load_surface_model(cut)
    junk = tmp_path / "junk.gsm"
    junk.write_bytes(b"\x00garbage" * 100)
    with pytest.raises(ValueError, match="corrupt"):
        load_surface_model(junk)
    # A flipped byte inside a stored member fails the zip CRC check.
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    bad = tmp_path / "flip.gsm"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(ValueError, match="corrupt|inconsistent"):
        load_surface_model(bad)


def _rewrite(src: Path, dst: Path, edit) -> None:
    with np.load(src) as d:
        arrays = {k: d[k] for k in d.files}
    header = json.loads(bytes(arrays.pop("__meta__")).decode())
    header, arrays = edit(header, arrays)
    with dst.open("wb") as fh:
        np.savez(fh, __meta__=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8), **arrays)


def test_foreign_newer_and_inconsistent_files_are_refused(model, tmp_path: Path) -> None:
    src = save_surface_model(tmp_path / "m.gsm", model)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(ValueError, match="no model header"):
        load_surface_model(other)

    def foreign(h, a):
        h["format"] = "something.else"
        return h, a

    def newer(h, a):
        h["version"] = smf.VERSION + 1
        return h, a

    def short_weights(h, a):
        a["surface_weights"] = a["surface_weights"][:-1]
        return h, a

    def no_frame(h, a):
        del h["model"]["frame"]
        return h, a

    for name, edit, msg in (("foreign", foreign, "not a geo_dmp_ros surface model"), ("newer", newer, "newer"),
                            ("short", short_weights, "inconsistent.*weights"), ("noframe", no_frame, "inconsistent.*frame")):
        dst = tmp_path / f"{name}.gsm"
        _rewrite(src, dst, edit)
        with pytest.raises(ValueError, match=msg):
            load_surface_model(dst)
    assert zipfile.is_zipfile(src)
