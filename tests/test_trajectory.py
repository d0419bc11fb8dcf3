"""Trajectory files: what goes in comes out, read back with plain h5py and a
hand-written extended-XYZ parser, not with the module's own reader alone."""

import os
import shlex
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from sim.trajectory import (FRAME, Trajectory, TrajectoryWriter,
                            load_trajectory, write_extxyz)

SCENE = 'n = 3\n[drive]\namplitude = 0.00953\n'
VERSION = "0.1.0-test"


def samples(T, n, seed=0):
    rng = np.random.default_rng(seed)
    t = 0.02 * np.arange(1, T + 1)
    return {
        "t": t,
        "pos": rng.normal(size=(T, n, 3)) * 0.01,
        "vel": rng.normal(size=(T, n, 3)) * 0.1,
        "omega": rng.normal(size=(T, n, 3)) * 10.0,
        "phase": 2 * np.pi * 1.5 * t,
    }


def write(path, s, *, chunk_samples=500, block=False):
    n = s["pos"].shape[1]
    with TrajectoryWriter(path, n, scene_toml=SCENE, version=VERSION,
                          chunk_samples=chunk_samples) as w:
        if block:
            w.append(s["t"], s["pos"], s["vel"], s["omega"], s["phase"])
        else:
            for i in range(len(s["t"])):
                w.append(s["t"][i], s["pos"][i], s["vel"][i], s["omega"][i],
                         s["phase"][i])
    return w


def assert_same(traj, s):
    for name in ("t", "pos", "vel", "omega", "phase"):
        np.testing.assert_array_equal(getattr(traj, name), s[name])


def test_round_trip_exact(tmp_path):
    s = samples(7, 3)
    path = tmp_path / "run.h5"
    write(path, s)
    traj = load_trajectory(path)
    assert_same(traj, s)
    assert (traj.n, traj.n_samples) == (3, 7)
    assert traj.scene_toml == SCENE and traj.version == VERSION
    assert traj.status == "complete" and traj.complete
    np.testing.assert_array_equal(traj.tracer_xy_m(2), s["pos"][:, 2, :2])
    assert not (tmp_path / "run.h5.partial").exists()


def test_file_is_self_describing_for_plain_h5py(tmp_path):
    s = samples(4, 2)
    path = tmp_path / "run.h5"
    write(path, s)
    with h5py.File(path, "r") as f:
        units = {k: f[k].attrs["units"] for k in ("t", "pos", "vel", "omega", "phase")}
        assert units == {"t": "s", "pos": "m", "vel": "m/s", "omega": "rad/s",
                         "phase": "rad"}
        assert f.attrs["frame"] == FRAME
        assert f.attrs["scene_toml"] == SCENE
        assert f.attrs["version"] == VERSION
        assert f.attrs["status"] == "complete"
        assert f.attrs["created_utc"].startswith("20")
        assert f["pos"].attrs["columns"] == "x, y, z"
        np.testing.assert_array_equal(f["vel"][()], s["vel"])
        # dimension scales, for xarray/netCDF-style readers
        assert f["pos"].dims[0][0].name == "/t"


@pytest.mark.parametrize("T, chunk", [(23, 5), (5, 5), (4, 5), (1, 3), (0, 4)])
def test_chunked_appends(tmp_path, T, chunk):
    s = samples(T, 4, seed=T)
    path = tmp_path / "run.h5"
    write(path, s, chunk_samples=chunk)
    assert_same(load_trajectory(path), s)
    with h5py.File(path, "r") as f:
        assert f["pos"].chunks == (chunk, 4, 3)


def test_block_appends_cross_chunks(tmp_path):
    s = samples(17, 2)
    path = tmp_path / "run.h5"
    n = 2
    with TrajectoryWriter(path, n, scene_toml=SCENE, version=VERSION,
                          chunk_samples=4) as w:
        for lo, hi in [(0, 3), (3, 11), (11, 12), (12, 17)]:
            w.append(s["t"][lo:hi], s["pos"][lo:hi], s["vel"][lo:hi],
                     s["omega"][lo:hi], s["phase"][lo:hi])
            assert w.n_samples == hi
            # memory stays flat: the buffer never holds more than a chunk
            assert w._buffered < 4
    assert_same(load_trajectory(path), s)


def test_exception_leaves_incomplete_file_with_samples_so_far(tmp_path):
    s = samples(13, 3)
    path = tmp_path / "run.h5"
    with pytest.raises(RuntimeError, match="overlap too large"):
        with TrajectoryWriter(path, 3, scene_toml=SCENE, version=VERSION,
                              chunk_samples=4) as w:
            for i in range(13):
                if i == 10:
                    raise RuntimeError("overlap too large at step 123")
                w.append(s["t"][i], s["pos"][i], s["vel"][i], s["omega"][i],
                         s["phase"][i])
    assert path.exists() and not Path(str(path) + ".partial").exists()
    traj = load_trajectory(path)
    assert traj.status.startswith("incomplete: RuntimeError: overlap too large")
    assert not traj.complete
    # the 10 samples appended before the error, buffered ones included
    assert_same(traj, {k: v[:10] for k, v in s.items()})


def test_partial_name_while_running_then_renamed(tmp_path):
    s = samples(3, 1)
    path = tmp_path / "run.h5"
    w = TrajectoryWriter(path, 1, scene_toml=SCENE, version=VERSION,
                         chunk_samples=2)
    partial = tmp_path / "run.h5.partial"
    assert partial.exists() and not path.exists()
    for i in range(3):
        w.append(s["t"][i], s["pos"][i], s["vel"][i], s["omega"][i], s["phase"][i])
    assert w.close() == path
    assert path.exists() and not partial.exists()
    w.close()  # twice is harmless
    with pytest.raises(ValueError, match="closed"):
        w.append(1.0, s["pos"][0], s["vel"][0], s["omega"][0], 0.0)


def test_killed_writer_leaves_readable_partial_file(tmp_path):
    # A separate process flushes two chunks, buffers more, and is SIGKILLed.
    path = tmp_path / "run.h5"
    code = textwrap.dedent(f"""
        import os, signal, numpy as np
        from sim.trajectory import TrajectoryWriter
        w = TrajectoryWriter({str(path)!r}, 2, scene_toml="x = 1", version="v",
                             chunk_samples=3)
        for i in range(8):
            z = np.full((2, 3), float(i))
            w.append(0.02 * (i + 1), z, z, z, float(i))
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parents[1],
                          capture_output=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    traj = load_trajectory(Path(str(path) + ".partial"))
    assert traj.status.startswith("incomplete")
    assert traj.n_samples == 6                      # two flushed chunks of 3
    np.testing.assert_array_equal(traj.pos[:, 0, 0], np.arange(6.0))


def test_load_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.h5"
    with pytest.raises(FileNotFoundError, match="nope.h5"):
        load_trajectory(missing)
    text = tmp_path / "text.h5"
    text.write_text("not hdf5")
    with pytest.raises(ValueError, match="not an HDF5 file.*text.h5"):
        load_trajectory(text)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["t"] = np.zeros(3)
    with pytest.raises(ValueError, match="other.h5.*missing dataset.*pos"):
        load_trajectory(other)


def test_bad_writer_input(tmp_path):
    path = tmp_path / "run.h5"
    with pytest.raises(ValueError, match="n must"):
        TrajectoryWriter(path, 0, scene_toml=SCENE, version=VERSION)
    with pytest.raises(ValueError, match="chunk_samples"):
        TrajectoryWriter(path, 2, scene_toml=SCENE, version=VERSION, chunk_samples=0)
    with TrajectoryWriter(path, 2, scene_toml=SCENE, version=VERSION) as w:
        z = np.zeros((2, 3))
        with pytest.raises(ValueError, match="pos must have shape"):
            w.append(0.0, np.zeros((3, 3)), z, z, 0.0)
        w.append(0.0, z, z, z, 0.0)
        with pytest.raises(ValueError, match="increase"):
            w.append(0.0, z, z, z, 0.0)
    assert load_trajectory(path).n_samples == 1


def test_trajectory_shape_checks():
    z = np.zeros((2, 3, 3))
    with pytest.raises(ValueError, match="vel must have the shape"):
        Trajectory(np.zeros(2), z, np.zeros((2, 2, 3)), z, np.zeros(2), "", "v", "complete")
    with pytest.raises(ValueError, match="status"):
        Trajectory(np.zeros(2), z, z, z, np.zeros(2), "", "v", "done")
    traj = Trajectory(np.zeros(2), z, z, z, np.zeros(2), "", "v", "complete")
    with pytest.raises(ValueError, match="k must"):
        traj.tracer_xy_m(3)


def parse_extxyz(path):
    """Minimal extended-XYZ reader: frames of (comment key/values, rows)."""
    lines = Path(path).read_text().splitlines()
    frames, i = [], 0
    while i < len(lines):
        n = int(lines[i])
        info = dict(kv.split("=", 1) for kv in shlex.split(lines[i + 1]))
        rows = [line.split() for line in lines[i + 2:i + 2 + n]]
        assert all(len(r) == 11 for r in rows)
        frames.append((info, rows))
        i += 2 + n
    return frames


def test_extxyz_parses_back(tmp_path):
    s = samples(5, 3, seed=4)
    traj = Trajectory(s["t"], s["pos"], s["vel"], s["omega"], s["phase"],
                      SCENE, VERSION, "complete")
    path = write_extxyz(traj, tmp_path / "run.xyz", every=2, tracer=1)
    frames = parse_extxyz(path)
    assert len(frames) == 3                           # samples 0, 2, 4
    for (info, rows), i in zip(frames, (0, 2, 4)):
        assert len(rows) == 3
        assert info["Properties"] == \
            "species:S:1:pos:R:3:velo:R:3:omega:R:3:radius:R:1"
        assert float(info["Time"]) == s["t"][i]
        assert float(info["Phase"]) == s["phase"][i]
        assert "pos:m" in info["Units"] and "velo:m/s" in info["Units"]
        lattice = np.array(info["Lattice"].split(), dtype=float).reshape(3, 3)
        np.testing.assert_allclose(np.diag(lattice), [0.1, 0.1, 0.02])
        assert [r[0] for r in rows] == ["G", "T", "G"]
        values = np.array([r[1:] for r in rows], dtype=float)
        np.testing.assert_array_equal(values[:, 0:3], s["pos"][i])
        np.testing.assert_array_equal(values[:, 3:6], s["vel"][i])
        np.testing.assert_array_equal(values[:, 6:9], s["omega"][i])
        np.testing.assert_array_equal(values[:, 9], 0.005)


def test_extxyz_bad_input(tmp_path):
    z = np.zeros((1, 2, 3))
    traj = Trajectory(np.zeros(1), z, z, z, np.zeros(1), "", "v", "complete")
    with pytest.raises(ValueError, match="every"):
        write_extxyz(traj, tmp_path / "a.xyz", every=0)
    with pytest.raises(ValueError, match="tracer"):
        write_extxyz(traj, tmp_path / "a.xyz", tracer=2)
    assert not os.path.exists(tmp_path / "a.xyz")


def _killed_partial(tmp_path, n_samples=8, chunk=3):
    """A ``.partial`` left by a SIGKILLed writer (still flagged open for writing)."""
    path = tmp_path / "run.h5"
    code = textwrap.dedent(f"""
        import os, signal, numpy as np
        from sim.trajectory import TrajectoryWriter
        w = TrajectoryWriter({str(path)!r}, 2, scene_toml="x = 1", version="v",
                             chunk_samples={chunk})
        for i in range({n_samples}):
            z = np.full((2, 3), float(i))
            w.append(0.02 * (i + 1), z, z, z, float(i))
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parents[1],
                          capture_output=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    return Path(str(path) + ".partial")


def _load_in_subprocess(path, timeout=60):
    """load_trajectory in a child, so that a hang fails the test instead of stalling it."""
    code = textwrap.dedent(f"""
        from sim.trajectory import load_trajectory
        try:
            load_trajectory({str(path)!r})
        except ValueError as err:
            print("ValueError:", err)
        else:
            print("loaded")
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parents[1],
                          capture_output=True, timeout=timeout, text=True)
    return proc.stdout + proc.stderr


@pytest.mark.parametrize("source", ["complete", "killed"])
@pytest.mark.parametrize("cut", [100, 2048, "half", "last byte"])
def test_truncated_file_fails_at_once_naming_it(tmp_path, source, cut):
    if source == "complete":
        whole = tmp_path / "run.h5"
        write(whole, samples(40, 3), chunk_samples=7)
    else:
        whole = _killed_partial(tmp_path, n_samples=40, chunk=7)
    data = whole.read_bytes()
    size = {"half": len(data) // 2, "last byte": len(data) - 1}.get(cut, cut)
    assert size < len(data)
    cut_path = tmp_path / "cut.h5"
    cut_path.write_bytes(data[:size])
    # (before the fix an SWMR retry loop slept here until killed)
    out = _load_in_subprocess(cut_path)
    assert "ValueError" in out and "cut.h5" in out and "truncated" in out, out


def test_killed_partial_of_a_longer_run_still_loads_fully_flushed_blocks(tmp_path):
    partial = _killed_partial(tmp_path, n_samples=40, chunk=7)
    traj = load_trajectory(partial)
    assert traj.n_samples == 35                     # five flushed blocks of 7
    np.testing.assert_array_equal(traj.pos[:, 1, 2], np.arange(35.0))


def _chunk_offset(path, name, chunk=0):
    with h5py.File(path, "r") as f:
        return f[name].id.get_chunk_info(chunk).byte_offset


@pytest.mark.parametrize("name", ["t", "pos", "vel", "omega", "phase"])
def test_a_flipped_byte_in_the_data_is_detected(tmp_path, name):
    path = tmp_path / "run.h5"
    s = samples(12, 3)
    write(path, s, chunk_samples=5)
    data = bytearray(path.read_bytes())
    offset = _chunk_offset(path, name, chunk=1) + 9   # inside the second block
    data[offset] ^= 0x10
    path.write_bytes(bytes(data))
    with h5py.File(path, "r") as f:                   # HDF5 itself does not notice
        assert not np.array_equal(f[name][()], s[name])
    with pytest.raises(ValueError, match=rf"run.h5.*checksum.*{name}.*samples 5\.\.9"):
        load_trajectory(path)


def test_samples_without_their_checksum_are_left_out(tmp_path):
    # a writer killed between writing a block and its checksum row
    path = tmp_path / "run.h5"
    s = samples(12, 3)
    write(path, s, chunk_samples=5)
    with h5py.File(path, "r+") as f:
        assert list(f["checksum_end"][()]) == [5, 10, 12]
        f["checksum"].resize(2, axis=0)
        f["checksum_end"].resize(2, axis=0)
    traj = load_trajectory(path)
    assert traj.n_samples == 10
    np.testing.assert_array_equal(traj.pos, s["pos"][:10])


def test_checksums_cover_flushed_partial_blocks(tmp_path):
    path = tmp_path / "run.h5"
    s = samples(9, 2)
    with TrajectoryWriter(path, 2, scene_toml=SCENE, version=VERSION, chunk_samples=4) as w:
        for i in range(9):
            w.append(s["t"][i], s["pos"][i], s["vel"][i], s["omega"][i], s["phase"][i])
            if i in (1, 6):
                w.flush()
    with h5py.File(path, "r") as f:
        assert list(f["checksum_end"][()]) == [2, 6, 7, 9]
        # independent of the module: zlib over the raw little-endian bytes
        import zlib
        assert int(f["checksum"][1, 1]) == zlib.crc32(s["pos"][2:6].astype("<f8").tobytes())
    assert_same(load_trajectory(path), s)


def test_format_1_files_without_checksums_still_load(tmp_path):
    path = tmp_path / "run.h5"
    s = samples(6, 2)
    write(path, s)
    with h5py.File(path, "r+") as f:
        del f["checksum"], f["checksum_end"]
        f.attrs["format"] = "swirling-clusters trajectory 1"
    assert_same(load_trajectory(path), s)
    with h5py.File(path, "r+") as f:
        f.attrs["format"] = "swirling-clusters trajectory 9"
    with pytest.raises(ValueError, match="unknown trajectory format"):
        load_trajectory(path)
