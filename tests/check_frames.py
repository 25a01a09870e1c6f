"""Decodes a run's VTU frames and checks them against history.csv: every indexed frame exists and
decodes, its time matches a history row, and its largest x-displacement equals max_ux."""
import csv
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tools"))
import vtu  # noqa: E402

out = sys.argv[1]
rows = list(csv.DictReader(open(os.path.join(out, "history.csv"))))
frames = vtu.index(os.path.join(out, "bending_cylinder.pvd"))
assert len(frames) == len(rows) and len(frames) >= 2, (len(frames), len(rows))
for (t, rel), row in zip(frames, rows):
    f = vtu.read(os.path.join(out, rel))
    assert abs(f["time"] - float(row["time"])) <= 1e-9 * max(1.0, t), (f["time"], row["time"])
    assert sorted(f["id"].tolist()) == list(range(f["n"])), "ids are not a permutation"
    for name in ("displacement", "velocity", "J", "von_mises", "sigma_zz"):
        assert np.all(np.isfinite(f[name])), name
    max_ux = float(f["displacement"][:, 0].max())
    assert abs(max_ux - float(row["max_ux"])) <= 1e-6 * max(1.0, abs(max_ux)), (max_ux, row["max_ux"])
print(f"{len(frames)} frames decode and agree with history.csv")
