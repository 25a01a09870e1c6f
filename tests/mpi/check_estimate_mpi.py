"""A run on several ranks prints its estimate per rank before it allocates (the largest rank's
particles with ghosts, memory per rank against a limit per rank), the estimate bounds what the
run then measures (summary.json "ranks": the largest part and its ghosts; each rank's peak
resident memory), a body one process is refused under a memory limit runs on the ranks under
it (no rank holds the whole body), and the memory guard refuses, with exit 2 and nothing
written, a run whose memory per rank exceeds the limit per rank.

Usage: check_estimate_mpi.py MPIEXEC ULSPH SCENE OUT_DIR"""
import json
import os
import shutil
import subprocess
import sys

mpiexec, ulsph, scene, out = sys.argv[1:5]
ranks = 3
# The 128k cylinder: on the stencil loops a process's fixed memory (its libraries, MPI's on a rank)
# is most of a smaller body's estimate, and the division by the ranks shows past it.
args = ["run", scene, "--set", "discretization.spacing=0.02", "--set", "scene.end_time=0.002", "--threads", "1",
        "--progress", "off", "--set", "output.frames=false"]
# Each rank's peak resident memory, from a wrapper that starts that rank's ulsph (its child) and
# writes the figure to a file of its own (the ranks' standard outputs interleave).
peak_dir = os.path.join(out, "estimate_peaks")
shutil.rmtree(peak_dir, ignore_errors=True)
os.makedirs(peak_dir)
wrapper = ("import os, resource, subprocess, sys; code = subprocess.call(sys.argv[2:]); "
           "rank = os.environ.get('OMPI_COMM_WORLD_RANK', os.environ.get('PMI_RANK', '?')); "
           "open(os.path.join(sys.argv[1], rank), 'w').write("
           "str(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024)); "
           "sys.exit(code)")

d = os.path.join(out, "estimate")
shutil.rmtree(d, ignore_errors=True)
p = subprocess.run([mpiexec, "-n", str(ranks), sys.executable, "-c", wrapper, peak_dir, ulsph] + args + ["--out", d],
                   capture_output=True, text=True, timeout=300)
assert p.returncode == 0, (p.returncode, p.stdout, p.stderr)
line = next((l for l in p.stdout.splitlines() if l.startswith("estimate")), "")
assert line.startswith(f"estimate per rank: ") and f" particles on {ranks} ranks, the largest rank " in line, line
assert " per rank (limit " in line and " per rank, 80% of the available " in line, line
assert p.stdout.index(line) < p.stdout.index("completed:"), "the estimate comes before the run"
s = json.load(open(os.path.join(d, "summary.json")))
e, measured = s["estimate"], s["ranks"]
assert e["processes"] == measured["processes"] == ranks, (e, measured)
# The model (the bisection of the body's box) bounds the partition's largest part and its ghosts.
assert measured["particles_max"] <= e["rank_particles"] <= 1.5 * measured["particles_max"], (e, measured)
assert 0 < measured["ghosts_max"] <= e["rank_ghosts"] <= 3 * measured["ghosts_max"], (e, measured)
peaks = {int(r): float(open(os.path.join(peak_dir, r)).read()) for r in os.listdir(peak_dir)}
assert sorted(peaks) == list(range(ranks)), (sorted(peaks), p.stdout)
for r in range(ranks):
    assert 0.25 * e["memory_bytes"] <= peaks[r] <= e["memory_bytes"], (r, peaks[r], e["memory_bytes"])
print(f"{ranks} ranks: estimated largest part {e['rank_particles']:.0f} particles ({e['rank_ghosts']:.0f} ghosts), "
      f"measured {measured['particles_max']} ({measured['ghosts_max']}); memory per rank estimated "
      f"{e['memory_bytes'] / 1e6:.1f} MB, peaks " + ", ".join(f"{peaks[r] / 1e6:.1f}" for r in range(ranks)) + " MB")

# One process's estimate, and limits around it and the ranks' estimate.
one = subprocess.run([ulsph] + args + ["--out", os.path.join(out, "estimate_one"), "--max-memory", "1GB"],
                     capture_output=True, text=True, timeout=300)
assert one.returncode == 0, (one.stdout, one.stderr)
whole = json.load(open(os.path.join(out, "estimate_one", "summary.json")))["estimate"]["memory_bytes"]
assert e["memory_bytes"] < 0.6 * whole, (e["memory_bytes"], whole)


def run_limited(nranks, limit, name):
    r_dir = os.path.join(out, name)
    shutil.rmtree(r_dir, ignore_errors=True)
    cmd = ([mpiexec, "-n", str(nranks)] if nranks > 1 else []) + [ulsph] + args + ["--out", r_dir, "--max-memory", str(limit)]
    return r_dir, subprocess.run(cmd, capture_output=True, text=True, timeout=300)


# Below one process's estimate: one process is refused, the ranks run.
limit = int(0.99 * whole)
r_dir, q = run_limited(1, limit, "estimate_limit_one")
assert q.returncode == 2 and not os.path.exists(r_dir), (q.returncode, q.stderr)
r_dir, q = run_limited(ranks, limit, "estimate_limit_ranks")
assert q.returncode == 0, (q.stdout, q.stderr)
print(f"--max-memory {limit}: one process is refused (estimate {whole / 1e6:.1f} MB), {ranks} ranks run "
      f"({e['memory_bytes'] / 1e6:.1f} MB per rank)")
# Below the ranks' estimate per rank: refused on every rank, rank 0 alone saying why.
limit = int(0.99 * e["memory_bytes"])
r_dir, q = run_limited(ranks, limit, "estimate_limit_refused")
assert q.returncode == 2, (q.returncode, q.stdout, q.stderr)
assert not os.path.exists(r_dir), os.listdir(r_dir)
assert f"per rank on the largest of {ranks} ranks" in q.stderr and "per rank (set by --max-memory)" in q.stderr, q.stderr
assert q.stderr.count("the run needs about") == 1, q.stderr
print(f"--max-memory {limit}: {ranks} ranks are refused: " + q.stderr.strip().splitlines()[0][:160])
