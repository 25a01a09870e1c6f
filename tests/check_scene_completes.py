"""A shipped scene file runs as shipped to its end: `ulsph run SCENE` with only the spacing
coarsened (twice the file's discretization.spacing, to keep the run to seconds) exits 0, its
summary.json says "completed" at the file's scene.end_time, with the formulation the file names
(formulation.kind; the engine's default, TL, when the file has none), and its history reaches the
end time with J > 0 throughout.

Usage: check_scene_completes.py ULSPH SCENE_FILE OUT_DIR"""
import csv
import json
import os
import shutil
import subprocess
import sys
import tomllib

ulsph, scene_path, out = sys.argv[1:4]
name = os.path.basename(scene_path)
scene = tomllib.load(open(scene_path, "rb"))
spacing = scene["discretization"]["spacing"]
coarse = 2.0 * spacing
end_time = scene["scene"]["end_time"]
kind = scene.get("formulation", {}).get("kind", "total")
shutil.rmtree(out, ignore_errors=True)
cmd = [ulsph, "run", scene_path, "--set", f"discretization.spacing={coarse:g}", "--out", out, "--threads", "1",
       "--progress", "off"]
print("+", " ".join(cmd), flush=True)
r = subprocess.run(cmd, capture_output=True, text=True)
failures = []
if r.returncode != 0:
    failures.append(f"exit {r.returncode}: {(r.stderr or r.stdout).strip()[-600:]}")
summary_path = os.path.join(out, "summary.json")
if not os.path.exists(summary_path):
    failures.append("no summary.json")
else:
    s = json.load(open(summary_path))
    if s["status"] != "completed":
        failures.append(f"status {s['status']}: {s.get('message', '')}")
    if s["formulation"] != kind:
        failures.append(f"ran formulation {s['formulation']!r}, the file ships {kind!r}")
    if not s["final_time"] >= end_time * (1 - 1e-9):
        failures.append(f"final time {s['final_time']} s, the scene's end_time is {end_time} s")
    rows = list(csv.DictReader(open(os.path.join(out, "history.csv"))))
    if not rows or float(rows[-1]["time"]) < end_time * (1 - 1e-9):
        failures.append(f"history.csv ends at {rows[-1]['time'] if rows else 'no row'}")
    min_j = min(float(row["min_J"]) for row in rows) if rows else float("nan")
    if not min_j > 0:
        failures.append(f"min J {min_j} in history.csv")
    print(f"{name}: {s['formulation']}, dx = {coarse:g} m (the file: {spacing:g}), {s['particles']} particles, "
          f"{s['steps']} steps, status {s['status']} at t = {s['final_time']:.6g} s, min J {min_j:.3f}")
if failures:
    print("\n".join(f"FAIL: {name}: {f}" for f in failures))
    sys.exit(1)
print("ok")
