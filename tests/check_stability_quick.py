"""tools/stability --quick runs and its CSV says what each run did: the columns are there, every
run that did not complete has its failure message, and at least one run fails with one (the
quick suite's fixed time step of 12x the CFL step is above the plate's 2 / omega_max).

Usage: check_stability_quick.py TOOLS_DIR ULSPH OUT_DIR"""
import csv
import os
import shutil
import subprocess
import sys

tools, ulsph, out = sys.argv[1:4]
shutil.rmtree(out, ignore_errors=True)  # the tool's cache does not know that ulsph was rebuilt
subprocess.run(["/usr/bin/python3", os.path.join(tools, "stability"), "--quick", "--out", out, "--ulsph", ulsph],
               check=True)
rows = list(csv.DictReader(open(os.path.join(out, "stability.csv"))))
need = ["case", "formulation", "status", "message", "min_J", "max_mode_indicator", "energy_drift", "dt", "steps",
        "wall_seconds"]
missing = [c for c in need if c not in rows[0]]
assert not missing, f"stability.csv lacks the columns {missing}"
assert len(rows) == 16, f"the quick suite is 4 cases x 4 formulations, got {len(rows)} rows"
statuses = {"completed", "completed-distorted", "failed", "stopped"}
for r in rows:
    where = f"{r['case']} / {r['formulation']}"
    assert r["status"] in statuses, f"{where}: status {r['status']!r}"
    if r["status"] != "completed":
        assert r["message"].strip(), f"{where}: {r['status']} without a message"
    assert int(r["steps"]) > 0 and float(r["dt"]) > 0 and r["min_J"] != "", where
failed = [r for r in rows if r["status"] == "failed"]
assert failed, "no run failed: the 12x CFL step should"
too_large = [r for r in rows if r["case"] == "plate_dt12x"]
assert all(r["status"] == "failed" and "run failed" not in r["message"] and "time step" in r["message"]
           for r in too_large), [(r["formulation"], r["status"], r["message"]) for r in too_large]
for name in ("stability.md", "stability.png"):
    assert os.path.getsize(os.path.join(out, name)) > 0, name
print(f"{len(rows)} runs: " + ", ".join(f"{s} {sum(r['status'] == s for r in rows)}" for s in sorted(statuses)))
for r in failed:
    print(f"  failed: {r['case']} / {r['formulation']}: {r['message'][:160]}")
