"""tools/study plate --quick: the CSV has the issue's columns, every run a status, every completed
run a finite error; the period is the engine's own measure; the figure and the table are written;
a second call reuses the cached runs; a wrong scene or option is a clear error.

Usage: check_study.py TOOLS_DIR ULSPH OUT_DIR
"""
import csv
import json
import math
import os
import shutil
import subprocess
import sys

tools, ulsph, out = sys.argv[1:4]
env = dict(os.environ, ULSPH=ulsph)
study = [os.path.join(tools, "study")]  # its shebang: Debian's /usr/bin/python3
shutil.rmtree(out, ignore_errors=True)
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)


def run(args):
    return subprocess.run(study + args, env=env, text=True, capture_output=True)


p = run(["plate", "--quick", "--out", out])
if p.returncode != 0:
    sys.exit(f"tools/study plate --quick exited {p.returncode}:\n{p.stdout}\n{p.stderr}")
check("[4/4]" in p.stdout, f"no progress line 'run 4 of 4' in:\n{p.stdout}")
required = ["scene", "formulation", "spacing", "eta", "update_every", "kernel", "h_over_dx", "cfl", "particles",
            "steps", "threads", "wall_seconds", "status", "error", "peak_error", "peak_time_error", "message"]
with open(os.path.join(out, "study.csv")) as f:
    reader = csv.DictReader(f)
    missing = [c for c in required if c not in reader.fieldnames]
    rows = list(reader)
check(not missing, f"study.csv lacks the columns {missing}")
check(len(rows) == 4, f"study.csv has {len(rows)} rows, expected 2 spacings x 2 formulations")
# The formulation column speaks the scene files' words (formulation.kind); the variant's keys have columns.
check({r["formulation"] for r in rows} == {"total", "updated"}, f"formulations {sorted({r['formulation'] for r in rows})}")
check("hessian" in reader.fieldnames, "study.csv lacks the column hessian")
for r in rows:
    want_k = "3" if r["formulation"] == "updated" else ""
    check(r["update_every"] == want_k and r["hessian"] == "" and r["eta"] == "",
          f"{r['key']}: update_every '{r['update_every']}', hessian '{r['hessian']}', eta '{r['eta']}' "
          f"(expected '{want_k}', '', '')")
check(any(r.get("pareto") == "yes" for r in rows), "no run is on the Pareto front")
for r in rows:
    tag = f"{r['formulation']} dx {r['spacing']}"
    check(r["status"] in ("completed", "failed", "stopped", "error"), f"{tag}: status '{r['status']}'")
    check(r["threads"] == "1", f"{tag}: threads '{r['threads']}'")
    if r["status"] == "completed":
        for c in ("error", "peak_error", "peak_time_error", "wall_seconds"):
            v = float(r[c]) if r[c] else math.nan
            check(math.isfinite(v), f"{tag}: {c} = '{r[c]}' is not finite")
        # The period error is the engine's own zero-crossing measure (summary.json).
        s = json.load(open(os.path.join(out, "runs", r["key"], "summary.json")))
        check(abs(float(r["period_error"]) - s["period_error"]) <= 1e-5 * abs(s["period_error"]),
              f"{tag}: period_error {r['period_error']} differs from summary.json's {s['period_error']}")
        check(abs(float(r["error"]) - abs(s["period_error"])) <= 1e-5 * abs(s["period_error"]),
              f"{tag}: error {r['error']} is not |period_error|")
    else:
        check(r["message"], f"{tag}: status {r['status']} without a message")
with open(os.path.join(out, "study.png"), "rb") as f:
    check(f.read(8) == b"\x89PNG\r\n\x1a\n", "study.png is not a PNG")
md = open(os.path.join(out, "study.md")).read()
check("tools/study plate --quick" in md and "CPU" in md and "Reference:" in md, "study.md lacks the command, "
      "CPU or reference")

# The scene files' words select the same runs as the short names (the cache is reused).
p = run(["plate", "--quick", "--formulations", "total,updated", "--out", out])
check(p.returncode == 0 and "4 runs (4 cached)" in p.stdout, f"the second call did not reuse the runs:\n{p.stdout}")
p = run(["no_such_scene", "--out", out])
check(p.returncode != 0 and "unknown scene 'no_such_scene'" in p.stderr, f"unknown scene: {p.stderr}")
p = run(["plate", "--formulations", "tl,bogus", "--out", out])
check(p.returncode != 0 and "unknown formulation 'bogus'" in p.stderr, f"unknown formulation: {p.stderr}")
p = run(["plate", "--quick", "--kernel", "bogus", "--out", out])
check(p.returncode != 0 and "discretization.kernel" in p.stderr, f"bad kernel: {p.stderr}")

if failures:
    sys.exit("check_study: " + "\n".join(failures))
print("check_study: ok")
