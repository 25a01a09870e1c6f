"""The memory estimate printed before a run bounds the peak resident memory the run then
measures (summary.json: estimate.memory_bytes vs peak_memory_bytes), without being absurdly
above it, for each formulation in 3-D and 2-D.

Usage: check_memory_estimate.py ULSPH SCENES_DIR OUT_DIR"""
import json
import os
import subprocess
import sys

ulsph, scenes, out = sys.argv[1:4]
# A few steps each, past the first reference updates (every 3 steps), and the stabilized operator
# without updates (the lattice stencil).
cases = [("bending_cylinder", "0.04", "0.001", f) for f in ("total", "updated", "stabilized", "stabilized_no_updates")] + \
        [("punch", "0.0002", "1e-5", f) for f in ("total", "stabilized", "stabilized_no_updates")]
for scene, dx, end, form in cases:
    d = os.path.join(out, f"{scene}_{form}")
    kind = ["--set", f"formulation.kind={form}"]
    if form == "stabilized_no_updates":
        kind = ["--set", "formulation.kind=stabilized", "--set", "formulation.update_every=0"]
    subprocess.run([ulsph, "run", os.path.join(scenes, scene + ".toml"), "--set", f"discretization.spacing={dx}",
                    *kind, "--set", f"scene.end_time={end}", "--threads", "2",
                    "--progress", "off", "--out", d], check=True, stdout=subprocess.DEVNULL)
    s = json.load(open(os.path.join(d, "summary.json")))
    est, peak = s["estimate"]["memory_bytes"], s["peak_memory_bytes"]
    ratio = peak / est
    print(f"{scene} {form} ({s['pair_loops_used']}): {s['particles']} particles, estimate {est / 1e6:.1f} MB, peak {peak / 1e6:.1f} MB "
          f"({ratio:.2f} of the estimate)")
    assert 0.3 <= ratio <= 1.0, (scene, form, ratio)
