"""``replicate bench study``: what accuracy costs in time, one study (issue 14).

Five parts (see replicate/study/): integrator × dt × friction against
restitution, energy drift and the observables (a Pareto front); each
effect's cost and what it does; cost and memory against N up to 10⁴; the
camera side per frame and end to end; the whole protocol's wall time
predicted and checked on a Dask LocalCluster. Results stream to
``--out`` (one CSV per part, written after every unit: a killed study
resumes); ``--docs DIR`` also writes DIR/STUDY.md and DIR/study/.
"""
from __future__ import annotations


def add_parser(bench) -> None:
    parser = bench.add_parser("study", help="accuracy vs cost: the whole study, resumable",
                              description=__doc__)
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="a few minutes (fewer dt, N, seeds)")
    size.add_argument("--tiny", action="store_true", help="seconds: checks that it runs")
    parser.add_argument("--parts", default=None, metavar="LIST",
                        help="comma-separated parts (default all): " + ", ".join(
                            ("p1_restitution", "p1_energy", "p1_cost", "p1_obs", "p2_cost", "p2_obs",
                             "p3_scale", "p3_peers", "p4_camera", "p4_e2e", "p5_sweeps")))
    parser.add_argument("--out", default="runs/study", help="output folder (default runs/study)")
    parser.add_argument("--docs", default=None, metavar="DIR",
                        help="also write DIR/STUDY.md and the figures and small CSVs to DIR/study/")
    parser.add_argument("--no-progress", action="store_true")
    parser.set_defaults(func=run)


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from replicate.study import CONFIGS, PARTS, run_study, write_outputs

    cfg = CONFIGS["tiny" if args.tiny else "quick" if args.quick else "default"]
    parts = tuple(p for p in (args.parts or ",".join(PARTS)).split(",") if p)
    for p in parts:
        if p not in PARTS:
            raise ValueError(f"--parts: {p!r} is not a part; allowed: {', '.join(PARTS)}")
    frames = run_study(cfg, args.out, parts=parts, progress=not args.no_progress)
    from replicate.study.runner import part_frames

    s = write_outputs(cfg, args.out, part_frames(cfg, args.out), docs=args.docs)
    print(s["answer"]["sentence"])
    print(f"wrote {args.out}/STUDY.md" + (f" and {args.docs}/STUDY.md" if args.docs else ""))
    del frames
    return 0
