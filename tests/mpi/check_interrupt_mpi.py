"""A signal to the MPI launcher ends a run on several ranks truthfully: every rank stops at the
same step (a signal seen by one stops all), rank 0 writes the final history row, frame (a .pvtu
whose pieces, one per rank, are all on disk) and an "interrupted" summary, and no rank is left
running.

Open MPI's mpirun passes SIGINT and SIGTERM on to the ranks as SIGTERM, and exits nonzero itself.

Usage: check_interrupt_mpi.py MPIEXEC ULSPH SCENE OUT_DIR"""
import json
import os
import shutil
import signal
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from check_interrupt import rows, stopped_outputs, wait_for  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "tools"))
import vtu  # noqa: E402

mpiexec, ulsph, scene, out = sys.argv[1:5]
d = os.path.join(out, "interrupted")
shutil.rmtree(d, ignore_errors=True)
p = subprocess.Popen([mpiexec, "-n", "2", ulsph, "run", scene, "--set", "discretization.spacing=0.06",
                      "--set", "output.every=0.002", "--threads", "1", "--progress", "off", "--out", d],
                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
try:
    hist = os.path.join(d, "history.csv")
    wait_for(lambda: len(rows(hist)) >= 3 or p.poll() is not None, "three history rows")
    assert p.poll() is None, f"the run ended before the signal: {p.communicate()}"
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
finally:
    if p.poll() is None:
        p.kill()
        p.wait()
assert p.returncode != 0, (p.returncode, stdout, stderr)
s = json.load(open(os.path.join(d, "summary.json")))
assert s["status"] == "interrupted" and s["signal"] in (signal.SIGINT, signal.SIGTERM), (s["status"], stderr)
h = stopped_outputs(d, s)  # reads the last .pvtu's pieces (tools/vtu.py)
frames = vtu.index(os.path.join(d, "bending_cylinder.pvd"))
assert all(f.endswith(".pvtu") for _, f in frames), frames
last = vtu.read(os.path.join(d, frames[-1][1]))
assert last["pieces"] == 2 and sorted(last["id"]) == list(range(s["particles"])), (last["pieces"], last["n"])
listed = {os.path.basename(f) for _, f in frames}
on_disk = set(os.listdir(os.path.join(d, "frames")))
pieces = {f[:-len(".pvtu")] + f"_{r}.vtu" for f in listed for r in range(2)}
assert on_disk == listed | pieces, sorted(on_disk ^ (listed | pieces))  # no temporary, no unlisted frame
print(f"2 ranks: launcher exit {p.returncode}, interrupted by signal {s['signal']} at step {s['steps']} of "
      f"{s['planned_steps']}, {len(h)} rows and frames")
