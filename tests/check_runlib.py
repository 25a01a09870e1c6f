"""tools/runlib.py's band_mean, the punch's force error per depth band (tools/results punch): the
mean of a constant is the constant, of a line its value at the band's middle, of a parabola its
integral over the band; samples need not fall on the band's ends; a history that stops inside the
band, or starts after it begins, gives None.

Usage: check_runlib.py TOOLS_DIR
"""
import sys

import numpy as np

sys.path.insert(0, sys.argv[1])
import runlib  # noqa: E402

failures = []


def near(got, want, what, tol=1e-9):
    if got is None or abs(got - want) > tol * max(1.0, abs(want)):
        failures.append(f"{what}: got {got}, expected {want}")


x = np.linspace(0.0, 5.0, 51)  # 0.1 apart, as the punch's outputs are in mm
near(runlib.band_mean(x, np.full_like(x, 7.0), 0.5, 1.5), 7.0, "constant")
near(runlib.band_mean(x, 3.0 * x + 1.0, 1.5, 2.5), 3.0 * 2.0 + 1.0, "line")
near(runlib.band_mean(x, 3.0 * x + 1.0, 0.55, 1.37), 3.0 * 0.96 + 1.0, "line, band ends between samples")
# A parabola sampled finely: its exact mean over [1, 3] is (27 - 1) / 3 / 2 = 13/3.
xf = np.linspace(0.0, 5.0, 5001)
near(runlib.band_mean(xf, xf ** 2, 1.0, 3.0, samples=4001), 13.0 / 3.0, "parabola", tol=1e-6)
# Piecewise: a step from 0 to 1 at x = 2 (between the samples 1.9 and 2.0 is a ramp), band [1.5, 2.5].
step = np.where(x >= 2.0 - 1e-12, 1.0, 0.0)
near(runlib.band_mean(x, step, 1.5, 2.5, samples=1001), 0.55, "step", tol=1e-3)
short = x[x <= 4.2]
if runlib.band_mean(short, short, 3.5, 4.5) is not None:
    failures.append("a history that stops at 4.2 gave a mean over [3.5, 4.5]")
if runlib.band_mean(short, short, 3.2, 4.2) is None:
    failures.append("a history that reaches 4.2 gave no mean over [3.2, 4.2]")
late = x[x >= 1.0]
if runlib.band_mean(late, late, 0.5, 1.5) is not None:
    failures.append("a history that starts at 1.0 gave a mean over [0.5, 1.5]")
if runlib.band_mean(x[:1], x[:1], 0.0, 0.0 + 1e-3) is not None:
    failures.append("a single sample gave a mean")

if failures:
    sys.exit("check_runlib.py:\n  " + "\n  ".join(failures))
print("runlib.band_mean: all checks passed")
