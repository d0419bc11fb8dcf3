"""The simulator's verbs: simulate, restitution, bench sim (tiny cases)."""

import h5py
import numpy as np
import pytest

from replicate.cli import main
from sim import Scene


def test_simulate_writes_a_self_describing_trajectory(tmp_path, capsys):
    out = tmp_path / "run.h5"
    xyz = tmp_path / "run.xyz"
    scene_file = tmp_path / "scene.toml"
    Scene().replace(**{"run.n": 5, "run.integrator": "verlet"}).save(scene_file)
    # flags override the file
    rc = main(["simulate", "--config", str(scene_file), "--n", "3", "--relax", "0.1",
               "--record", "0.1", "--out", str(out), "--xyz", str(xyz), "--no-progress"])
    assert rc == 0
    with h5py.File(out) as f:
        assert f["pos"].shape == (5, 3, 3)
        scene = Scene.from_toml(f.attrs["scene_toml"])
        assert f.attrs["status"] == "complete"
        assert "version" in f.attrs
        assert f["t"][0] == pytest.approx(0.1)
        assert np.allclose(np.diff(f["t"][:]), 0.02)
    assert scene.run.n == 3 and scene.run.integrator == "verlet" and scene.run.record == 0.1
    assert xyz.read_text().startswith("3\n")
    assert "e = 0.68" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--n", "0"], "run.n = 0"),
    (["--n", "79"], "allowed 1 … 78"),
    (["--dt", "0.001"], "too large for the contact"),
    (["--record", "0.03"], "not a multiple"),
])
def test_simulate_refuses_bad_input_before_compute(tmp_path, capsys, argv, message):
    out = tmp_path / "run.h5"
    assert main(["simulate", "--out", str(out), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_restitution_verb_prints_e(capsys):
    assert main(["restitution", "--speed", "0.1"]) == 0
    assert "e = 0.683" in capsys.readouterr().out


def test_bench_sim_runs_on_a_tiny_case(tmp_path, capsys):
    assert main(["bench", "sim", "--n", "2", "--integrator", "verlet", "--steps", "50",
                 "--out", str(tmp_path)]) == 0
    assert (tmp_path / "bench_sim.csv").exists() and (tmp_path / "bench_sim.png").exists()
    assert "µs/step" in capsys.readouterr().out


def test_bench_accuracy_runs_on_a_tiny_case(tmp_path, capsys):
    assert main(["bench", "accuracy", "--n", "2", "--seeds", "2", "--relax", "0.02",
                 "--record", "0.1", "--cases", "verlet:5e-5,verlet:2.5e-5", "--out", str(tmp_path),
                 "--no-progress"]) == 0
    import pandas as pd

    table = pd.read_csv(tmp_path / "bench_accuracy.csv")
    assert len(table) == 2 and set(table.seeds) == {2}
    assert (tmp_path / "bench_accuracy.png").exists()
    assert "reference case: verlet:2.5e-05:impulse" in capsys.readouterr().out
    assert main(["bench", "accuracy", "--cases", "rk4:1e-5"]) == 2


def test_simulate_starts_from_a_csv_state_or_continues_a_run(tmp_path):
    csv = tmp_path / "start.csv"
    csv.write_text("x,y,z,vx,vy,vz,wx,wy,wz\n"
                   "-0.0050005,0,0,0.05,0,0,0,0,0\n0.0050005,0,0,-0.05,0,0,0,0,0\n")
    scene = tmp_path / "collide.toml"
    Scene().replace(**{"effects.pairs": True, "effects.wall": False, "effects.bottom": "none",
                       "effects.roughness": False, "effects.rolling": False,
                       "effects.gravity": False, "effects.drive": False}).save(scene)
    out = tmp_path / "collide.h5"
    assert main(["simulate", "--config", str(scene), "--initial", str(csv), "--relax", "0",
                 "--record", "0.1", "--out", str(out), "--no-progress"]) == 0
    with h5py.File(out) as f:
        v = f["vel"][-1, :, 0]
    # after the impact the spheres separate at e × 0.1 m/s (e = 0.683 at 0.1 m/s)
    assert v[1] - v[0] == pytest.approx(0.0683, abs=1e-3)
    more = tmp_path / "more.h5"
    assert main(["simulate", "--config", str(scene), "--initial", str(out), "--relax", "0",
                 "--record", "0.1", "--out", str(more), "--no-progress"]) == 0
    with h5py.File(out) as f, h5py.File(more) as g:
        assert g["t"][0] == f["t"][-1]
        assert np.array_equal(g["pos"][0], f["pos"][-1])
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n0,0\n")
    assert main(["simulate", "--initial", str(bad), "--out", str(tmp_path / "x.h5")]) == 2


def test_a_soft_scene_runs_even_where_e_cannot_be_computed(tmp_path, capsys):
    # Y = 1: an impact at 0.1 m/s would overlap 9 mm, beyond what the model
    # allows, so there is no e to print; the run itself is valid and must start
    scene = tmp_path / "soft.toml"
    Scene().replace(**{"contact.youngs": 1.0, "effects.gravity": False, "effects.drive": False,
                       "effects.roughness": False, "effects.rolling": False,
                       "run.n": 3}).save(scene)
    out = tmp_path / "soft.h5"
    assert main(["simulate", "--config", str(scene), "--relax", "0", "--record", "0.04",
                 "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "scene: N = 3" in printed and "e = " not in printed
    assert out.exists()


def _killed_run(tmp_path):
    import signal
    import subprocess
    import sys
    import textwrap
    from pathlib import Path

    path = tmp_path / "killed.h5"
    code = textwrap.dedent(f"""
        import os, signal, numpy as np
        from sim.trajectory import TrajectoryWriter
        w = TrajectoryWriter({str(path)!r}, 2, scene_toml="", version="v", chunk_samples=2)
        for i in range(5):
            pos = np.array([[0.01 + 0.001 * i, 0.0, 0.005], [-0.01, 0.0, 0.005]])
            w.append(0.02 * i, pos, 0 * pos, 0 * pos, 0.0)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parents[1],
                          capture_output=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    return Path(str(path) + ".partial")


def test_render_reads_the_partial_a_killed_run_leaves(tmp_path, capsys):
    partial = _killed_run(tmp_path)
    frames = tmp_path / "frames"
    assert main(["render", str(partial), "--out", str(frames), "--tracer", "0"]) == 0
    assert "rendered 4 frames" in capsys.readouterr().out     # two flushed blocks of 2
    assert len(list(frames.glob("*.png"))) == 4


def test_a_truncated_trajectory_as_initial_state_fails_at_once(tmp_path, capsys):
    whole = tmp_path / "whole.h5"
    from sim.trajectory import TrajectoryWriter

    with TrajectoryWriter(whole, 2, scene_toml="", version="v", chunk_samples=3) as w:
        for i in range(10):
            w.append(0.02 * i, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), 0.0)
    cut = tmp_path / "cut.h5"
    cut.write_bytes(whole.read_bytes()[:2048])
    assert main(["simulate", "--initial", str(cut), "--out", str(tmp_path / "x.h5")]) == 2
    err = capsys.readouterr().err
    assert "cut.h5" in err and "truncated" in err


def test_simulate_refuses_an_overlapping_initial_state(tmp_path, capsys):
    csv = tmp_path / "overlap.csv"
    z = 0.005 - 25.4e-6
    csv.write_text("x,y,z,vx,vy,vz,wx,wy,wz\n"
                   f"0,0,{z},0,0,0,0,0,0\n0.0095,0,{z},0,0,0,0,0,0\n")
    assert main(["simulate", "--initial", str(csv), "--out", str(tmp_path / "x.h5")]) == 2
    assert "spheres 0 and 1 of the initial state overlap by 500 µm" in capsys.readouterr().err
