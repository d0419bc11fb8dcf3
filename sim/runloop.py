"""The one run loop: relax, then sample; used by :func:`sim.simulate` and the pipeline."""

from __future__ import annotations

from typing import Callable, Iterator


def run_samples(simulation, progress: Callable[[int, int], None] | None = None) -> Iterator:
    """Relax for ``run.relax``, then yield the ``run.record_samples`` samples.

    Parameters
    ----------
    simulation : sim.simulate.Simulation
        Moved on in place; its scene's ``run`` sets the times.
    progress : callable(steps_done, steps_total), optional
        Called after every chunk of at most one sample interval of steps.

    Yields
    ------
    (t, state) : (float, sim.simulate.State)
        Sample k = 0 … K−1 at t = t0 + relax + k · sample_interval (s), K =
        record / sample_interval. A run that goes unstable raises
        :class:`sim.simulate.InstabilityError` from the loop.
    """
    run = simulation.scene.run
    per_sample = run.steps_per_sample
    samples = run.record_samples
    relax = run.relax_steps
    total = relax + max(samples - 1, 0) * per_sample
    done = 0
    chunk = max(per_sample, 1)
    while done < relax:
        k = min(chunk, relax - done)
        simulation.advance(k)
        done += k
        if progress is not None:
            progress(done, total)
    for sample in range(samples):
        if sample > 0:
            simulation.advance(per_sample)
            done += per_sample
            if progress is not None:
                progress(done, total)
        yield simulation.time, simulation.state
