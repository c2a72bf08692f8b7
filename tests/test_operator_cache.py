"""The on-disk operator cache of the fast model (build_operators(..., cache_dir=...), issue 17 item 4).

A cache that cannot be written warns and hands back the operators it built; a file is written under a
unique temporary name and moved into place atomically (concurrent builders in threads or processes
never fail and never see a partial file); everything stored is under the file's digest and a file
whose stored request or scalars disagree with what was asked is rebuilt with a warning.
"""

import hashlib
import json
import os
import re
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import piezotail_env as pt
from piezotail_env.fluid.linear import operators as op_mod
from piezotail_env.fluid.linear.operators import (
    OperatorCacheWarning,
    build_operators,
    operator_cache_key,
)

CFG = pt.TailConfig(n_spanwise=4, n_chordwise=4)
DT = pt.default_time_step(CFG, 5.0)
OPTS = {"wake_length_chords": 0.5}
ARRAYS = ("ainv", "wake_op", "wake_half_a", "wake_half_b", "group_start", "p_gen", "q_hist", "z_q", "z_v")
SCALARS = ("speed", "rho", "dt", "nx", "ny", "n_panels", "n_dof", "capacity", "n_half", "wake_lumping")


@pytest.fixture(scope="module")
def reference():
    return build_operators(CFG, DT, OPTS)


def _assert_same(ops, ref):
    for name in ARRAYS:
        assert np.array_equal(getattr(ops, name), getattr(ref, name)), name
    for name in SCALARS:
        assert getattr(ops, name) == getattr(ref, name), name


def _cache_file(cache_dir: Path) -> Path:
    return cache_dir / f"fast-{operator_cache_key(CFG, DT, OPTS)}.npz"


def _build_quietly(cache_dir):
    """build_operators that fails the test on any warning (a clean cache must not warn)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return build_operators(CFG, DT, OPTS, cache_dir=cache_dir)


def _read(path: Path) -> tuple[dict, dict]:
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    return json.loads(str(data.pop("__meta__"))), data


def _write(path: Path, meta: dict, data: dict) -> None:
    with open(path, "wb") as fh:
        np.savez(fh, __meta__=np.array(json.dumps(meta)), **data)


# ---------------------------------------------------------------------------- concurrency
def test_four_threads_building_one_cache_all_succeed(tmp_path, reference):
    """The temporary name was f".tmp{pid}.npz": threads of one process shared it and the losers'
    os.replace raised FileNotFoundError (5 of 5 trials). Now every builder gets correct operators."""
    for trial in range(5):
        cache = tmp_path / f"trial{trial}"
        barrier = threading.Barrier(4)
        results: list = [None] * 4
        errors: list = []

        def work(i, cache=cache, barrier=barrier, results=results, errors=errors):
            try:
                barrier.wait()
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    results[i] = build_operators(CFG, DT, OPTS, cache_dir=cache)
                errors.extend(f"warning: {w.message}" for w in caught if w.category is OperatorCacheWarning)
            except BaseException as exc:  # noqa: BLE001 - reported by the assertion below
                errors.append(repr(exc))

        threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert errors == [], f"trial {trial}: {errors}"
        for ops in results:
            _assert_same(ops, reference)
        assert sorted(p.name for p in cache.iterdir()) == [_cache_file(cache).name]  # no temporaries
        loaded = _build_quietly(cache)
        assert loaded.stations is None
        _assert_same(loaded, reference)


_CHILD = """
import hashlib, sys, time, warnings
from pathlib import Path
import piezotail_env as pt
from piezotail_env.fluid.linear.operators import OperatorCacheWarning, build_operators
warnings.simplefilter("error", OperatorCacheWarning)
cache, go = Path(sys.argv[1]), Path(sys.argv[2])
cfg = pt.TailConfig(n_spanwise=4, n_chordwise=4)
dt = pt.default_time_step(cfg, 5.0)
Path(sys.argv[3]).touch()
while not go.exists():
    time.sleep(0.002)
ops = build_operators(cfg, dt, {"wake_length_chords": 0.5}, cache_dir=cache)
h = hashlib.sha256(ops.ainv.tobytes() + ops.wake_op.tobytes() + ops.p_gen.tobytes()).hexdigest()
print(h, ops.speed, ops.capacity)
"""


def test_two_processes_building_one_cache_both_succeed(tmp_path, reference):
    cache, go = tmp_path / "cache", tmp_path / "go"
    ready = [tmp_path / f"ready{i}" for i in range(2)]
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _CHILD, str(cache), str(go), str(r)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for r in ready
    ]
    try:
        for _ in range(6000):
            if all(r.exists() for r in ready) or any(p.poll() is not None for p in procs):
                break
            time.sleep(0.01)
        go.touch()
        outs = [p.communicate(timeout=120) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    expected = hashlib.sha256(
        reference.ainv.tobytes() + reference.wake_op.tobytes() + reference.p_gen.tobytes()
    ).hexdigest()
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert out.split() == [expected, repr(reference.speed), str(reference.capacity)]
    assert sorted(p.name for p in cache.iterdir()) == [_cache_file(cache).name]
    _assert_same(_build_quietly(cache), reference)


# ---------------------------------------------------------------------------- odd cache folders
def _assert_warns_and_builds(cache_dir, reason_pattern, reference):
    with pytest.warns(OperatorCacheWarning, match=reason_pattern) as caught:
        ops = build_operators(CFG, DT, OPTS, cache_dir=cache_dir)
    assert any(str(cache_dir) in str(w.message) for w in caught), [str(w.message) for w in caught]
    assert ops.stations is not None  # built here, not loaded
    _assert_same(ops, reference)
    return ops


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux procfs")
def test_unwritable_cache_dir_warns_and_returns_the_operators(reference):
    _assert_warns_and_builds("/proc/self", "could not write", reference)


def test_cache_dir_that_is_a_regular_file_warns(tmp_path, reference):
    not_a_dir = tmp_path / "plain-file"
    not_a_dir.write_text("not a folder")
    _assert_warns_and_builds(not_a_dir, "could not write", reference)
    assert not_a_dir.read_text() == "not a folder"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain-file"]


def test_cache_dir_below_a_regular_file_warns(tmp_path, reference):
    (tmp_path / "plain-file").write_text("x")
    _assert_warns_and_builds(tmp_path / "plain-file" / "sub", "could not write", reference)


def test_directory_in_place_of_the_cache_file_warns_and_leaves_no_temporaries(tmp_path, reference):
    blocker = _cache_file(tmp_path)
    blocker.mkdir()
    (blocker / "keep").write_text("mine")
    _assert_warns_and_builds(tmp_path, "could not write", reference)
    assert sorted(p.name for p in tmp_path.iterdir()) == [blocker.name]  # no .tmp files
    assert (blocker / "keep").read_text() == "mine"


def _partial_write(file) -> None:
    if hasattr(file, "write"):
        file.write(b"PK\x03\x04 partial")
    else:
        Path(file).write_bytes(b"PK\x03\x04 partial")


def test_a_failed_write_removes_its_temporary_file(tmp_path, monkeypatch, reference):
    """A write that fails midway (disk full) warns, returns the operators, leaves nothing behind."""

    def broken_savez(file, *args, **kwds):
        _partial_write(file)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(op_mod.np, "savez", broken_savez)
    _assert_warns_and_builds(tmp_path, "No space left", reference)
    assert list(tmp_path.iterdir()) == []


def test_an_interrupted_write_removes_its_temporary_file_and_reraises(tmp_path, monkeypatch):
    def interrupted(file, *args, **kwds):
        _partial_write(file)
        raise KeyboardInterrupt

    monkeypatch.setattr(op_mod.np, "savez", interrupted)
    with pytest.raises(KeyboardInterrupt):
        build_operators(CFG, DT, OPTS, cache_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_cache_file_mode_follows_the_umask(tmp_path):
    """Like any new file (0o666 less the umask), not mkstemp's private 0o600."""
    old = os.umask(0o022)
    try:
        _build_quietly(tmp_path)
    finally:
        os.umask(old)
    assert _cache_file(tmp_path).stat().st_mode & 0o777 == 0o644


# ---------------------------------------------------------------------------- stored metadata
@pytest.mark.parametrize(
    ("field", "value"),
    [("speed", 1.0), ("rho", 1.0), ("dt", 1e-3), ("capacity", 3), ("n_dof", 2), ("wake_lumping", 0.0)],
)
def test_tampered_stored_scalar_is_detected_and_rebuilt(tmp_path, reference, field, value):
    """The scalars were stored outside the digest: an edited 'speed' was loaded unnoticed."""
    _build_quietly(tmp_path)
    path = _cache_file(tmp_path)
    meta, data = _read(path)
    assert meta["scalars"][field] != value
    meta["scalars"][field] = value
    _write(path, meta, data)
    with pytest.warns(OperatorCacheWarning, match=re.escape(str(path))):
        ops = build_operators(CFG, DT, OPTS, cache_dir=tmp_path)
    assert ops.stations is not None  # rebuilt, not loaded
    _assert_same(ops, reference)
    loaded = _build_quietly(tmp_path)  # the rewritten file is good again
    assert loaded.stations is None
    _assert_same(loaded, reference)


@pytest.mark.parametrize(
    ("field", "factor", "reason"),
    [("speed", 2.0, "speed"), ("rho", 0.5, "rho"), ("dt", 2.0, "dt"), ("nx", 2, "nx"),
     ("capacity", 2, "wake_op has shape"), ("n_dof", 2, "z_q has shape"),
     ("n_groups", 2, "group_start has shape")],
)  # fmt: skip
def test_resigned_file_whose_scalars_disagree_with_the_request_is_rebuilt(
    tmp_path, reference, field, factor, reason
):
    """Even with a consistent digest, the stored scalars must be those of the request (speed, rho, dt,
    lattice) and agree with the stored arrays' shapes (capacity, n_dof, n_groups)."""
    _build_quietly(tmp_path)
    path = _cache_file(tmp_path)
    meta, data = _read(path)
    meta["scalars"][field] = factor * meta["scalars"][field]
    meta["digest"] = op_mod._file_digest(data, meta)
    _write(path, meta, data)
    with pytest.warns(OperatorCacheWarning, match=reason):
        ops = build_operators(CFG, DT, OPTS, cache_dir=tmp_path)
    assert ops.stations is not None
    _assert_same(ops, reference)


def test_file_of_another_request_under_this_name_is_rebuilt_with_a_warning(tmp_path, reference):
    other = CFG.replace(fluid_density=998.0)
    build_operators(other, DT, OPTS, cache_dir=tmp_path / "other")
    (src,) = (tmp_path / "other").glob("fast-*.npz")
    dst = _cache_file(tmp_path)
    dst.write_bytes(src.read_bytes())
    with pytest.warns(OperatorCacheWarning, match="fluid_density|key"):
        ops = build_operators(CFG, DT, OPTS, cache_dir=tmp_path)
    assert ops.stations is not None and ops.rho == CFG.fluid_density
    _assert_same(ops, reference)


def test_tampered_array_is_detected(tmp_path, reference):
    _build_quietly(tmp_path)
    path = _cache_file(tmp_path)
    meta, data = _read(path)
    data["ainv"] = data["ainv"].copy()
    data["ainv"][0, 0] += 1.0
    _write(path, meta, data)
    with pytest.warns(OperatorCacheWarning, match="digest"):
        ops = build_operators(CFG, DT, OPTS, cache_dir=tmp_path)
    _assert_same(ops, reference)


def test_unreadable_file_is_rebuilt_with_a_warning(tmp_path, reference):
    _cache_file(tmp_path).write_bytes(b"garbage")
    with pytest.warns(OperatorCacheWarning, match="could not read"):
        ops = build_operators(CFG, DT, OPTS, cache_dir=tmp_path)
    _assert_same(ops, reference)
    assert _build_quietly(tmp_path).stations is None


def test_key_covers_every_input():
    base = operator_cache_key(CFG, DT, OPTS)
    assert operator_cache_key(CFG, DT, OPTS) == base
    assert operator_cache_key(CFG.replace(freestream_speed_m_s=0.34), DT, OPTS) != base
    assert operator_cache_key(CFG.replace(rho_infinity=1.0), DT, OPTS) != base
    assert operator_cache_key(CFG, np.nextafter(DT, 1.0), OPTS) != base
    assert operator_cache_key(CFG, DT, {"wake_length_chords": 0.6}) != base
    assert operator_cache_key(CFG, DT, OPTS, wake_lumping=0.0) != base
    # a numpy scalar in the configuration is the same request as the Python number
    assert operator_cache_key(CFG.replace(fluid_density=np.float64(1000.0)), DT, OPTS) == base
    assert operator_cache_key(CFG.replace(n_elements=np.int64(8)), DT, OPTS) == base
