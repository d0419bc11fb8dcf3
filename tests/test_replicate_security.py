"""Hard cases of the sweep's files and cluster: crafted results, forged results, the lock, TLS."""
from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from replicate.pipeline import PipelineOptions
from replicate.sweep import (CorruptResult, SweepLock, SweepLocked, SweepSpec, decode_point,
                             encode_point, folder_key, load_point, plan, result_size_limit)
from sim import Scene

ROOT = Path(__file__).resolve().parents[1]


def tiny_point():
    spec = SweepSpec(Scene().replace(**{"run.relax": 0.5, "run.record": 1.0}).to_toml(), (2,),
                     (0,), PipelineOptions())
    return plan(spec)[0][0]


def fake_result(point, secret):
    """A well-formed result of the right shapes for ``point`` (T = 50 samples, N = 2)."""
    scene = point.scene()
    T, N = scene.run.record_samples, scene.run.n
    rng = np.random.default_rng(1)
    arrays = {"t": np.arange(T) * 0.02, "tracer_true_xy": rng.normal(size=(T, 2)),
              "track_xy_mm": rng.normal(size=(T, 2)),
              "P_sim_counts": np.zeros((256, 256), np.int64),
              "P_cam_counts": np.zeros((256, 256), np.int64),
              "final_pos": rng.normal(size=(N, 3)), "final_vel": np.zeros((N, 3)),
              "final_omega": np.zeros((N, 3)), "t_end": np.array([1.5])}
    return encode_point(point, {"N": N, "key": point.key}, arrays, PipelineOptions(), secret)


def zip_bomb(n_bytes: int, members=("t",)) -> bytes:
    """An npz whose members each inflate to ``n_bytes`` of zeros (written in 8 MiB pieces)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in members:
            header = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                header, {"descr": "|u1", "fortran_order": False, "shape": (n_bytes,)})
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                f.write(header.getvalue())
                chunk = bytes(8 << 20)
                left = n_bytes
                while left:
                    f.write(chunk[:min(left, len(chunk))])
                    left -= min(left, len(chunk))
    return buf.getvalue()


def test_the_size_limit_follows_from_n_and_the_record_length():
    point = tiny_point()
    scene = point.scene()
    # the arrays of one point: (5 T + 9 N + 1) floats and two 256 x 256 int64 histograms
    arrays_bytes = 8 * (5 * 50 + 9 * 2 + 1) + 2 * 8 * 256 * 256
    limit = result_size_limit(scene)
    assert arrays_bytes < limit <= arrays_bytes + (4 << 20)
    longer = scene.replace(**{"run.record": 100.0, "run.n": 78})
    assert result_size_limit(longer) - limit == 8 * (5 * (5000 - 50) + 9 * 76)
    data = fake_result(point, b"k" * 32)
    assert len(data) < limit
    meta, arrays = decode_point(data, point.key, secret=b"k" * 32, max_bytes=limit)
    assert arrays["P_sim_counts"].shape == (256, 256) and meta["n"] == 2


def test_a_zip_bomb_is_refused_before_it_is_inflated():
    point = tiny_point()
    limit = result_size_limit(point.scene())
    bomb = zip_bomb(64 << 20, members=("t", "final_pos"))  # 128 MiB of zeros
    assert len(bomb) < 1 << 20           # in a file of under 1 MiB
    tracemalloc.start()
    t0 = time.perf_counter()
    with pytest.raises(CorruptResult, match="declares .* bytes uncompressed"):
        decode_point(bomb, point.key, max_bytes=limit)
    elapsed = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 2 * len(bomb) + (1 << 20), f"peak {peak} B"   # the file's bytes, nothing more
    assert elapsed < 5.0


def test_a_header_that_claims_more_than_its_member_is_refused(tmp_path):
    point = tiny_point()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            header, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
        zf.writestr("t.npy", header.getvalue() + bytes(80))
    tracemalloc.start()
    with pytest.raises(CorruptResult, match="header claims"):
        decode_point(buf.getvalue(), max_bytes=1 << 20)
    assert tracemalloc.get_traced_memory()[1] < 1 << 20
    tracemalloc.stop()
    # an oversize file on disk is refused from its size alone, without reading it
    secret = folder_key(tmp_path)
    path = point.path(tmp_path)
    path.parent.mkdir(parents=True)
    with open(path, "wb") as f:
        f.truncate(result_size_limit(point.scene()) + 1)   # sparse: no disk used
    with pytest.raises(CorruptResult, match="bytes on disk"):
        load_point(tmp_path, point, secret)


def test_a_forged_result_with_a_recomputed_checksum_is_refused(tmp_path):
    point = tiny_point()
    secret = folder_key(tmp_path)
    assert (tmp_path / ".sweep-key").stat().st_mode & 0o777 == 0o600
    assert folder_key(tmp_path) == secret                  # created once, then read
    good = fake_result(point, secret)
    path = point.path(tmp_path)
    path.parent.mkdir(parents=True)
    path.write_bytes(good)
    assert load_point(tmp_path, point, secret)[0]["key"] == point.key
    # the forger edits the record and recomputes the SHA-256, but has no key
    meta, arrays = decode_point(good)
    meta["record"]["N"] = 99
    forged_unsigned = encode_point(point, meta["record"], arrays, PipelineOptions(), None)
    forged_other_key = encode_point(point, meta["record"], arrays, PipelineOptions(), b"x" * 32)
    decode_point(forged_unsigned)                           # the plain checksum is fine
    for forged, why in ((forged_unsigned, "not signed"), (forged_other_key, "HMAC")):
        path.write_bytes(forged)
        with pytest.raises(CorruptResult, match=why):
            load_point(tmp_path, point, secret)


def test_a_key_file_readable_by_others_is_refused(tmp_path):
    folder_key(tmp_path)
    os.chmod(tmp_path / ".sweep-key", 0o644)
    with pytest.raises(PermissionError, match="readable by others"):
        folder_key(tmp_path)


HOLD = """
import sys, time
from replicate.sweep import SweepLock
with SweepLock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(60)
"""


def test_a_second_sweep_in_the_same_folder_is_refused_naming_the_holder(tmp_path):
    from replicate.cli import main

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path)], env=env,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(SweepLocked, match=f"pid {holder.pid} on host"):
            with SweepLock(tmp_path):
                pass
        err = io.StringIO()
        import contextlib

        with contextlib.redirect_stderr(err):
            rc = main(["run", "--n", "2", "--relax", "0.5", "--record", "1", "--jobs", "1",
                       "--no-progress", "--out", str(tmp_path)])
        assert rc == 2
        line = err.getvalue().strip()
        assert "in use by another sweep" in line and f"pid {holder.pid}" in line
        assert "\n" not in line and "Traceback" not in line
        assert not (tmp_path / "sweep.json").exists() and not (tmp_path / "results").exists()
    finally:
        holder.kill()
        holder.wait()
    # its holder died (kill -9): the lock is free, and the next sweep says it took it over
    logs = []
    with SweepLock(tmp_path, log=logs.append) as lock:
        assert f"pid {holder.pid}" in lock.stale
        info = json.loads((tmp_path / "sweep.lock").read_text())
        assert info["pid"] == os.getpid() and info["started"] <= time.time()
    assert any("stale" in m for m in logs)
    with SweepLock(tmp_path) as lock:    # released cleanly: nothing stale
        assert lock.stale is None


_UNTRUSTED_CLIENT = """
import sys
import distributed
from distributed.security import Security
address, own = sys.argv[1], sys.argv[2] == "1"
try:
    client = distributed.Client(address, security=Security.temporary() if own else None,
                                timeout="3s")
except Exception as exc:
    print(type(exc).__name__, exc)
    sys.exit(3)
client.close()
sys.exit(0)
"""


def _untrusted_client(address: str, own_credentials: bool):
    """A client in a fresh process, without the cluster's credentials (or with its own)."""
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-c", _UNTRUSTED_CLIENT, address,
                             "1" if own_credentials else "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_the_local_cluster_refuses_clients_without_its_credentials():
    pytest.importorskip("distributed")
    pytest.importorskip("cryptography")
    from replicate.sweep.executors import make_client

    client, cluster, trusted = make_client("local", n_workers=1)
    try:
        assert trusted and cluster.scheduler_address.startswith("tls://127.0.0.1:")
        assert client.submit(sum, [1, 2]).result(timeout=30) == 3
        plain = cluster.scheduler_address.replace("tls://", "tcp://")
        # Each untrusted client tries from a process of its own: a refused Client left to the
        # garbage collector can deadlock the next Client's event-loop start in the same
        # process (distributed's LoopRunner lock), which hung this test under CI.
        attempts = [_untrusted_client(address, own_credentials) for address, own_credentials in
                    ((plain, False), (cluster.scheduler_address, False),
                     (cluster.scheduler_address, True))]
        for attempt in attempts:
            out, _ = attempt.communicate(timeout=120)
            assert attempt.returncode == 3, out  # 3: refused; 0 would mean it connected
    finally:
        client.close()
        cluster.close()
