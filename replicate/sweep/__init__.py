"""The sweep over N and seeds: resumable, crash-safe, locked, local or on a Dask cluster.

The package, along the lines of what it holds:

* :mod:`~replicate.sweep.keys`: what to run (:class:`SweepSpec`), the plan
  of points and their keys (a changed parameter or code is a new key);
* :mod:`~replicate.sweep.codec`: the result files (checksum and keyed
  checksum, bounded decoding, atomic writes);
* :mod:`~replicate.sweep.worker`: what a worker does with one task (a point,
  or a chain of points);
* :mod:`~replicate.sweep.executors`: in this process, local processes, or
  a Dask cluster (TLS for the one we start);
* :mod:`~replicate.sweep.lock`: one sweep per folder;
* :mod:`~replicate.sweep.restitution`: claim C10's impacts as a sweep item;
* :mod:`~replicate.sweep.driver`: :func:`run_sweep` and :func:`load_results`.

Layout of a sweep folder: ``sweep.json`` (what was asked), ``sweep.lock``
(who runs it), ``.sweep-key`` (the keyed checksum's secret, mode 0600),
``results/N{N:03d}-s{seed}-{key[:16]}.npz`` (one per point),
``results/restitution-{key[:16]}.npz`` (C10), ``results/*.error.json`` (a
failed point).
"""
from replicate.sweep.codec import (COST_COLUMNS, KEY_FILE, CorruptResult, decode_point,
                                   encode_point, folder_key, load_point, result_size_limit,
                                   write_atomic, write_point)
from replicate.sweep.driver import SweepOutcome, load_results, run_sweep
from replicate.sweep.keys import (RESULT_FORMAT, Point, SweepSpec, code_digest, estimate_cost,
                                  plan)
from replicate.sweep.lock import LOCK_FILE, SweepLock, SweepLocked
from replicate.sweep.restitution import compute_restitution, load_restitution
from replicate.sweep.worker import run_task

__all__ = ["SweepSpec", "Point", "plan", "run_sweep", "load_point", "write_point",
           "load_results", "SweepOutcome", "RESULT_FORMAT", "COST_COLUMNS", "estimate_cost",
           "decode_point", "encode_point", "write_atomic", "CorruptResult", "code_digest",
           "run_task", "folder_key", "KEY_FILE", "result_size_limit", "SweepLock",
           "SweepLocked", "LOCK_FILE", "load_restitution", "compute_restitution"]
