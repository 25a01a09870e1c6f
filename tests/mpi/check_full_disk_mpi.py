"""A rank that cannot write its piece of a frame (a full disk, as a file-size limit on rank 1
only) fails the run on every rank before the frame is listed: exit 4, rank 1 names its file and
the system's reason, rank 0's summary.json says "failed" naming the rank, no temporary is left,
and no .pvtu lists a missing piece.

Usage: check_full_disk_mpi.py MPIEXEC ULSPH SCENE OUT_DIR"""
import json
import os
import shutil
import subprocess
import sys

mpiexec, ulsph, scene, out = sys.argv[1:5]
d = os.path.join(out, "full_disk")
shutil.rmtree(d, ignore_errors=True)
# 16 blocks (8 or 16 kB): rank 1's first piece of the coarse cylinder is about 18 kB.
rank1_full = ('if [ "${OMPI_COMM_WORLD_RANK:-$PMI_RANK}" = 1 ]; then trap "" XFSZ; ulimit -f 16; fi; exec "$@"')
p = subprocess.run([mpiexec, "-n", "2", "/bin/sh", "-c", rank1_full, "sh", ulsph, "run", scene, "--set",
                    "discretization.spacing=0.08", "--set", "scene.end_time=0.01", "--threads", "1", "--progress", "off",
                    "--out", d], capture_output=True, text=True, timeout=120)
assert p.returncode == 4, (p.returncode, p.stdout, p.stderr)
piece = os.path.join(d, "frames", "bending_cylinder_00000_1.vtu.tmp")
assert f"output error: error while writing {piece} (File too large)" in p.stderr, p.stderr
s = json.load(open(os.path.join(d, "summary.json")))
assert s["status"] == "failed" and "rank 1 could not write its piece of frame 0" in s["message"], s["message"]
left = [os.path.join(r, f) for r, _, fs in os.walk(d) for f in fs if f.endswith(".tmp")]
assert not left, left
frames = os.listdir(os.path.join(d, "frames"))
assert not [f for f in frames if f.endswith(".pvtu")], frames  # the frame was never listed
assert not os.path.exists(os.path.join(d, "bending_cylinder.pvd")), "a .pvd lists a frame with a missing piece"
print(f"rank 1's piece failed: exit {p.returncode}, summary: {s['message']}; left in frames/: {sorted(frames)}")
