"""mujoco-warp's solver load during a benchmark: iterations per world, the slowest world's,
constraint rows and contacts."""

from __future__ import annotations

from collections import Counter


class SolverLoad:
    """Samples of mujoco-warp's load, read at each skill status read of the executor
    (`sim.read_status`, which ends each `sim.run` too) while installed (a `with` block), or
    whenever `sample()` is called: the main solver's iterations in the last
    physics step (`solver_niter`, per world), the constraint rows per world (`nefc`) and the
    contacts of all worlds (`nacon`). A no-op for solvers without mujoco-warp data (MuJoCo
    C). One sample costs three small device-to-host copies, once per executor round (every
    10 or more frames), and is folded into running totals at once."""

    def __init__(self, sim) -> None:
        self.sim = sim
        self.data = getattr(sim.solver, "mjw_data", None)
        self.samples = 0
        self.worlds = 0
        self.histogram: Counter = Counter()  # world-samples by main-solver iteration count
        self.slowest_sum = 0  # the slowest world's iterations, summed over samples
        self.rows_sum = self.rows_max = self.rows_over = 0
        self.contacts_sum = self.contacts_max = 0

    def __enter__(self) -> SolverLoad:
        if self.data is not None:
            plain = self.sim.read_status

            def sampled_read():
                status = plain()
                self.sample()
                return status

            self.sim.read_status = sampled_read
        return self

    def __exit__(self, *exc) -> None:
        self.sim.__dict__.pop("read_status", None)  # back to the class's method

    def sample(self) -> None:
        import numpy as np

        iterations = self.data.solver_niter.numpy()
        rows = self.data.nefc.numpy()
        contacts = int(self.data.nacon.numpy()[0])
        values, counts = np.unique(iterations, return_counts=True)
        self.histogram.update(dict(zip(values.tolist(), counts.tolist(), strict=True)))
        self.samples += 1
        self.worlds = len(iterations)
        self.slowest_sum += int(iterations.max())
        self.rows_sum += int(rows.sum())
        self.rows_max = max(self.rows_max, int(rows.max()))
        # mujoco-warp counts the rows a world wanted; past njmax they were dropped.
        self.rows_over += int((rows > self.data.njmax).sum())
        self.contacts_sum += contacts
        self.contacts_max = max(self.contacts_max, contacts)

    def summary(self) -> dict:
        """{} without samples; else the means per world and sample, the slowest world's
        iterations (mean over samples), the maxima and how often each iteration count
        occurred."""
        if not self.samples:
            return {}
        world_samples = self.samples * self.worlds
        total = sum(k * c for k, c in self.histogram.items())
        return {
            "samples": self.samples,
            "iterations_mean": round(total / world_samples, 3),
            "slowest_world_iterations_mean": round(self.slowest_sum / self.samples, 3),
            "iterations_max": max(self.histogram),
            "iterations_histogram": dict(sorted(self.histogram.items())),
            "constraint_rows_mean": round(self.rows_sum / world_samples, 2),
            "constraint_rows_max": self.rows_max,
            "constraint_rows_allowed": int(self.data.njmax),
            "worlds_over_constraint_rows": self.rows_over,
            "contacts_per_world_mean": round(self.contacts_sum / world_samples, 2),
            "contacts_per_world_max": round(self.contacts_max / self.worlds, 2),
        }
