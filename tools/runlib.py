"""Shared helpers of the study tools: where the ulsph binary is, the machine a figure was measured
on, cached `ulsph run` invocations with an optional wall limit, and the measurements of a history.

Used by tools/study, tools/fe_reference and tools/results. Debian's /usr/bin/python3 with numpy (tools/setup).
"""
import csv
import datetime
import json
import os
import re
import resource
import signal
import subprocess

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = os.path.join(ROOT, "scenes")


def ulsph():
    """The ulsph binary: $ULSPH, else the Release build (tools/build)."""
    return os.environ.get("ULSPH", os.path.join(ROOT, "build", "release", "ulsph"))


def cpu_model():
    """The CPU's model name as lscpu gives it (/proc/cpuinfo if lscpu is missing)."""
    try:
        out = subprocess.run(["lscpu"], text=True, capture_output=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def machine():
    """CPU, cores, load average, UTC date and time, and the repository's commit."""
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], text=True,
                            capture_output=True).stdout.strip() or "unknown"
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "load": os.getloadavg(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "commit": commit}


def read_history(path):
    """history.csv as a dict of numpy columns (empty dict for a file without rows)."""
    rows = list(csv.DictReader(open(path)))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]} if rows else {}


def first_peak(t, y, drop=0.03):
    """First local maximum of y that is followed by a fall of at least `drop` of its value:
    (time, value, found). The maximum is refined by the parabola through it and its two
    neighbours. Without such a fall: the largest value and found = False. Values below 1e-6 of
    the largest are taken as zero: round-off before the motion starts is no peak."""
    y = np.asarray(y, dtype=float)
    scale = float(np.nanmax(np.abs(y))) if len(y) else 0.0
    y = np.where(np.abs(y) < 1e-6 * scale, 0.0, y)
    best = 0
    for k in range(1, len(y)):
        if y[k] > y[best]:
            best = k
        elif y[k] < (1.0 - drop) * y[best]:
            return _refine(t, y, best) + (True,)
    return float(t[best]), float(y[best]), False


def _refine(t, y, k):
    if k == 0 or k + 1 >= len(y):
        return float(t[k]), float(y[k])
    a, b, c = y[k - 1], y[k], y[k + 1]
    den = a - 2.0 * b + c
    if den >= 0.0:
        return float(t[k]), float(b)
    s = 0.5 * (a - c) / den  # vertex offset in samples, in [-0.5, 0.5] around a maximum sample
    dt = 0.5 * (t[k + 1] - t[k - 1])
    return float(t[k] + s * dt), float(b - 0.25 * (a - c) * s)


def rel_l2(t, y, t_ref, y_ref):
    """Relative L2 distance of the history (t, y) from (t_ref, y_ref), over the reference's times
    that (t, y) reached (y interpolated onto them)."""
    t_ref, y_ref = np.asarray(t_ref), np.asarray(y_ref)
    keep = t_ref <= t[-1] + 1e-12
    yi = np.interp(t_ref[keep], t, y)
    return float(np.sqrt(np.sum((yi - y_ref[keep]) ** 2) / np.sum(y_ref[keep] ** 2)))


def estimate_seconds(cmd):
    """The engine's own wall-time estimate of `cmd` (an `ulsph run` command), asked for by a
    --max-hours limit it is bound to exceed: (seconds, None), or (None, message) if the engine
    refused the run for another reason (a wrong key or value: its message)."""
    p = subprocess.run(cmd + ["--max-hours", "1e-12"], text=True, capture_output=True)
    m = re.search(r"about ([0-9.eE+-]+) hours on", p.stderr)
    if m:
        return float(m.group(1)) * 3600.0, None
    if p.returncode == 0:  # cannot happen with that limit; the run was done, so it is cheap
        return 0.0, None
    return None, p.stderr.strip() or f"exit code {p.returncode}"


def cached_run(cmd, out, wall_limit=None):
    """Runs `cmd` (an `ulsph run ... --out out` command) unless out/ holds a run of the same
    command (the binary's path aside) that ended by itself, or that a wall limit at least as large
    as this one stopped. With wall_limit (s) the run gets SIGINT after that long: the engine ends
    it as 'interrupted' with its outputs complete up to there.
    Returns (ran, record): record has the exit code, the wall limit that stopped the run (or None),
    the engine's last stderr line, the run's CPU time (user + system: with one thread, the wall
    time it takes on an idle core) and the 1-minute load average at its start and end, and is kept
    in out/run.json."""
    stamp = " ".join(cmd[1:])
    record_path = os.path.join(out, "run.json")
    if os.path.exists(record_path):
        rec = json.load(open(record_path))
        if rec.get("command") == stamp and "cpu_seconds" in rec:
            stopped = rec.get("wall_limit")
            if stopped is None or (wall_limit is not None and stopped >= wall_limit):
                return False, rec
    os.makedirs(out, exist_ok=True)
    for old in ("run.json", "summary.json", "history.csv"):
        if os.path.exists(os.path.join(out, old)):
            os.remove(os.path.join(out, old))
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.Popen(cmd, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _, err = p.communicate(timeout=wall_limit)
        limited = False
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGINT)
        _, err = p.communicate()
        limited = True
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # only this child was reaped since `before`
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    lines = [l for l in err.strip().splitlines() if l.strip()]
    rec = {"command": stamp, "exit_code": p.returncode, "wall_limit": wall_limit if limited else None,
           "stderr": lines[-1] if lines else "", "cpu_seconds": cpu, "load_at_start": load, "load_at_end": os.getloadavg()[0]}
    with open(record_path, "w") as f:
        json.dump(rec, f, indent=1)
    return True, rec


def band_mean(x, y, lo, hi, samples=201):
    """Mean of y(x) over the band [lo, hi] (y interpolated linearly between the samples, x
    non-decreasing; the trapezoid rule on `samples` points), or None when x does not cover the
    whole band."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if len(x) < 2 or x.min() > lo + 1e-12 * max(1.0, abs(lo)) or x.max() < hi - 1e-12 * max(1.0, abs(hi)):
        return None
    s = np.linspace(lo, hi, samples)
    v = np.interp(s, x, y)
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(s)) / (hi - lo))
