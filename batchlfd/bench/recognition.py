"""Recognition benchmark: how often a tracked demonstration is recognised exactly (skills and
their cubes, in order, nothing left unrecognised) against tracker jitter and frame rate.

Demonstrations come from :mod:`batchlfd.demo.demonstrator` (random plans over 3-10 cubes, every
habit on), with the tracker's other noise at the levels the recogniser is built for: 3 degrees
of orientation jitter, 5 cm single-frame glitches on 0.5% of the frames of every tracked body,
0.3 dropped-frame gaps a second of up to 0.1 s; once with the held cube named by the recorder,
once without. Seeds depend on the cell only, so a run is reproducible.
"""

from __future__ import annotations

import time

from batchlfd.demo.analysis import analyse
from batchlfd.demo.demonstrator import TrackerNoise, random_demonstration
from batchlfd.execute.stats import wilson_interval

OTHER_NOISE = {"orientation_deg": 3.0, "outlier_rate": 0.005, "drop_rate_hz": 0.3}


def run_recognition_bench(
    jitters_mm=(0.0, 2.0, 4.0, 8.0, 12.0),
    rates_hz=(30.0, 60.0, 90.0, 120.0),
    demos: int = 100,
    device: str = "cpu",
) -> dict:
    """Rows per (jitter, rate, held known): exact ones of the demonstrations, the 95%
    Wilson interval; and a table of exact percentages, one column per rate."""
    rows, table = [], []
    for jitter in jitters_mm:
        for known in (True, False):
            line = {"jitter_mm": jitter, "held": "known" if known else "inferred"}
            for rate in rates_hz:
                noise = TrackerNoise(jitter_mm=jitter, held_known=known, **OTHER_NOISE)
                exact = frames = 0
                t0 = time.perf_counter()
                for k in range(demos):
                    seed = int(rate) * 100_000 + int(jitter * 10) * 1_000 + k
                    p = random_demonstration(seed, cubes=(3, 10), moves=(2, 4), rate_hz=rate,
                                             noise=noise)  # fmt: skip
                    rec = analyse(p.demo, device=device).recognition
                    frames += p.demo.frame_count
                    labels = [e.label() for e in rec.episodes]
                    exact += labels == p.skills and not rec.unrecognised
                low, high = wilson_interval(exact, demos)
                rows.append({"jitter_mm": jitter, "rate_hz": rate, "held": line["held"],
                             "exact": exact, "demos": demos,
                             "wilson_low": low, "wilson_high": high,
                             "frames_per_s": frames / (time.perf_counter() - t0)})  # fmt: skip
                line[f"{rate:g} Hz"] = f"{100 * exact / demos:.1f}%"
            table.append(line)
    return {"exact_recognition": table, "rows": rows}
