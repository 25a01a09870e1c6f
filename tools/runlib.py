"""What the tools share: where the repository and the ulsph binary are, the machine a figure was
measured on, the outputs of a run (history, summary), `ulsph run` invocations with a wall limit
and a cache, the measurements of a history, and matplotlib for files.

Every tool of tools/ imports it (`import runlib`: a tool's own folder is on Python's path), as do
the checks of tests/. Debian's /usr/bin/python3 with numpy (tools/setup); matplotlib only for
pyplot().
"""
import collections
import csv
import datetime
import json
import os
import platform
import re
import resource
import signal
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = os.path.join(ROOT, "scenes")


def ulsph():
    """The ulsph binary: $ULSPH, else the Release build (tools/build)."""
    return os.environ.get("ULSPH", os.path.join(ROOT, "build", "release", "ulsph"))


def shown_path(path):
    """A path as a report names it: relative to the repository when inside it, else only its file
    name, so that committed reports never point outside the repository."""
    full = os.path.abspath(path)
    if full == ROOT or full.startswith(ROOT + os.sep):
        return os.path.relpath(full, ROOT)
    return "<outside the repository>/" + os.path.basename(full)


def lscpu():
    """lscpu's fields ("Model name", "Flags", ...) as a dict; empty when lscpu is missing."""
    try:
        out = subprocess.run(["lscpu"], text=True, capture_output=True).stdout
    except OSError:
        return {}
    fields = {}
    for line in out.splitlines():
        key, colon, value = line.partition(":")
        if colon:
            fields[key.strip()] = value.strip()
    return fields


def cpu_model():
    """The CPU's model name as lscpu gives it (/proc/cpuinfo if lscpu is missing)."""
    model = lscpu().get("Model name")
    if model:
        return model
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def commit():
    """The repository's commit (short), or "unknown" outside a git checkout."""
    return subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], text=True,
                          capture_output=True).stdout.strip() or "unknown"


def machine(**extra):
    """The machine a figure was measured on, for the record beside it: CPU model (lscpu), cores,
    the system, the UTC date and time, the repository's commit and the 1-minute load average now
    (the machine is shared: timings under load are slower); `extra` keys added."""
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "system": platform.platform(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "commit": commit(), "load": os.getloadavg()[0], **extra}


def emit(text, out=None):
    """A report's text to standard output, and to the file `out` when one is given."""
    sys.stdout.write(text)
    if out:
        with open(out, "w") as f:
            f.write(text)


def pyplot():
    """matplotlib.pyplot drawing to files (the Agg backend: no display needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def read_history(path):
    """history.csv as a dict of numpy columns (empty dict for a file without rows)."""
    rows = list(csv.DictReader(open(path)))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]} if rows else {}


def history(folder):
    """The history of the run in `folder` (its --out) as read_history gives it; {} when the run
    wrote none."""
    path = os.path.join(folder, "history.csv")
    return read_history(path) if os.path.exists(path) else {}


def summary(folder):
    """The run's summary.json as a dict; {} when it is missing or unreadable."""
    try:
        with open(os.path.join(folder, "summary.json")) as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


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


Finished = collections.namedtuple("Finished", "code stdout stderr limited cpu_seconds wall_seconds")


def run_limited(cmd, wall_limit=None):
    """Runs `cmd` (an `ulsph run` command), giving it SIGINT after wall_limit seconds if one is
    set: the engine then ends the run as 'interrupted', its outputs complete up to there.
    Returns Finished: the exit code, standard output and error, whether the limit stopped it, the
    run's CPU seconds (user + system: with one thread, the wall time it takes on an idle core)
    and its wall seconds."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.time()
    p = subprocess.Popen(cmd, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        out, err = p.communicate(timeout=wall_limit)
        limited = False
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGINT)
        out, err = p.communicate()
        limited = True
    wall = time.time() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # only this child was reaped since `before`
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return Finished(p.returncode, out, err, limited, cpu, wall)


def last_line(err, default=""):
    """The last non-blank line of a run's standard error (the engine's message), or default."""
    lines = [ln.strip() for ln in err.splitlines() if ln.strip()]
    return lines[-1] if lines else default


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
    r = run_limited(cmd, wall_limit)
    rec = {"command": stamp, "exit_code": r.code, "wall_limit": wall_limit if r.limited else None,
           "stderr": last_line(r.stderr), "cpu_seconds": r.cpu_seconds, "load_at_start": load,
           "load_at_end": os.getloadavg()[0]}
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
