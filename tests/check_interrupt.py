"""SIGINT and SIGTERM end a run cleanly: while it runs, summary.json says "running"; after the
signal the program exits 128 + signal with status "interrupted", a final history row at the
time it stopped, and a .pvd whose every frame exists and decodes.

Usage: check_interrupt.py ULSPH SCENE OUT_DIR"""
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tools"))
import vtu  # noqa: E402

def wait_for(cond, what, limit=120.0):
    """Polls until cond() holds; only a safety limit, no timing is asserted."""
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > limit:
            raise SystemExit(f"gave up waiting for {what}")
        time.sleep(0.05)


def rows(path):
    try:
        return list(csv.DictReader(open(path)))
    except (OSError, csv.Error):
        return []


def check(ulsph, scene, out, sig, name):
    d = os.path.join(out, name)
    shutil.rmtree(d, ignore_errors=True)
    p = subprocess.Popen([ulsph, "run", scene, "--set", "discretization.spacing=0.06", "--set", "output.every=0.002",
                          "--threads", "2", "--progress", "off", "--out", d],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        signalled(p, sig, name, d)
    finally:
        if p.poll() is None:  # a failed check must not leave the run going
            p.kill()
            p.wait()


def stopped_outputs(d, s):
    """The history's last row is at the time the run stopped, before its planned end; the .pvd
    lists a frame per row and the last one decodes at that time. Returns the history rows."""
    h = rows(os.path.join(d, "history.csv"))
    assert abs(float(h[-1]["time"]) - s["final_time"]) <= 1e-9, (h[-1]["time"], s["final_time"])
    assert s["steps"] < s["planned_steps"], (s["steps"], s["planned_steps"])
    frames = vtu.index(os.path.join(d, "bending_cylinder.pvd"))
    assert len(frames) == len(h) == s["frames"], (len(frames), len(h), s["frames"])
    last = vtu.read(os.path.join(d, frames[-1][1]))
    assert abs(last["time"] - s["final_time"]) <= 1e-9 and last["n"] == s["particles"]
    return h


def signalled(p, sig, name, d):
    hist = os.path.join(d, "history.csv")
    wait_for(lambda: len(rows(hist)) >= 3 or p.poll() is not None, "three history rows")
    assert p.poll() is None, f"the run ended before the signal: {p.communicate()}"
    running = json.load(open(os.path.join(d, "summary.json")))
    assert running["status"] == "running" and running["pid"] == p.pid, running
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode == 128 + sig, (p.returncode, stdout, stderr)
    s = json.load(open(os.path.join(d, "summary.json")))
    assert s["status"] == "interrupted" and s["signal"] == sig, s["status"]
    assert f"interrupted by signal {int(sig)}" in stderr, stderr
    h = stopped_outputs(d, s)
    print(f"{name}: exit {p.returncode}, interrupted at step {s['steps']} of {s['planned_steps']}, "
          f"{len(h)} rows and frames")


if __name__ == "__main__":
    for sig, name in ((signal.SIGINT, "SIGINT"), (signal.SIGTERM, "SIGTERM")):
        check(*sys.argv[1:4], sig, name)
