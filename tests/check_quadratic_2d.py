"""Compares the engine's quadratic-form weights (METHOD.md 6.2) with tools/sph_weights.py, an
independent numpy implementation, on the 12 x 12 unit grid (h = 1.3 dx, eta = 1, h = dx (1, 1)).

Usage: check_quadratic_2d.py DUMP_PROGRAM SPH_WEIGHTS_DIR
Checks G2, H2 h (neighbours) and the stabilized weights s (two-ring, self included) to 1e-12
relative to the largest weight of each kind."""
import subprocess
import sys

import numpy as np

dump, tools = sys.argv[1], sys.argv[2]
sys.path.insert(0, tools)
import sph_weights as sw  # noqa: E402

n = 12
X = np.array([[i, j] for i in range(n) for j in range(n)], float)
V = np.ones(len(X))
d = sw.separations(X)
h = 1.3
G = sw.corrected_gradient(d, V, h)
G2, H2 = sw.quadratic_mls(d, V, h)
hvec = np.ones(2)
S = sw.stabilized(G, H2, G2, 1.0, hvec)
expected = {"G2": G2, "H2h": np.einsum("ijab,b->ija", H2, hvec), "s": S}
mine = {k: np.zeros_like(v) for k, v in expected.items()}
seen = {k: np.zeros(v.shape[:2], bool) for k, v in expected.items()}
for line in subprocess.run([dump, "quadratic"], check=True, capture_output=True, text=True).stdout.splitlines():
    kind, i, j, *v = line.split()
    mine[kind][int(i), int(j)] = [float(x) for x in v]
    seen[kind][int(i), int(j)] = True
ok = True
for kind, ref in expected.items():
    off = ~np.eye(len(X), dtype=bool) if kind != "s" else np.ones((len(X), len(X)), bool)
    support = (np.abs(ref).max(axis=2) > 0) & off
    err = np.abs(np.where(off[..., None], mine[kind] - ref, 0.0)).max() / np.abs(ref).max()
    missing = (support & ~seen[kind]).sum()
    print(f"{kind:3s}: {seen[kind].sum()} weights, max |engine - numpy| / max |numpy| = {err:.2e}, missing {missing}")
    ok &= err < 1e-12 and missing == 0
sys.exit(0 if ok else 1)
