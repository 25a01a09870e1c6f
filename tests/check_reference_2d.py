"""Compares the engine's weights g_j(x_i), Hhat_j(x_i) and s_j(x_i) (METHOD.md sections 3 and 6) on
a 12 x 12 grid (h = 1.3 dx, eta = 1, h = dx (1, 1)) with numpy: with tools/sph_weights.py, the
project's own oracle (always), or with the script the method was first specified with
(stabilization_2d.py; an optional extra, registered only when tests/CMakeLists.txt finds a
checkout of it beside the repository).

Usage: check_reference_2d.py DUMP_PROGRAM (REFERENCE_SCRIPT | SPH_WEIGHTS_DIR)
Checks every weight to 1e-12 relative to the largest weight of its kind."""
import io
import os
import runpy
import subprocess
import sys
import contextlib

import numpy as np

dump, script = sys.argv[1], sys.argv[2]
if os.path.isdir(script):
    sys.path.insert(0, script)
    import sph_weights as sw  # noqa: E402
    X, _ = sw.lattice(12)
    W = sw.all_weights(sw.separations(X), np.ones(len(X)), 1.3, "cubic", forms=("paper",))
    G, Hh = W["G"], W["paper"][0]
    S = sw.stabilized(G, *W["paper"], 1.0, np.ones(2))
else:
    sys.argv = [script, "1.3"]
    with contextlib.redirect_stdout(io.StringIO()):
        ref = runpy.run_path(script)
    G, Hh, S = ref["G"], ref["Hh"], ref["S"]
N = G.shape[0]
hvec = np.ones(2)
mine = {"g": np.zeros_like(G), "H": np.zeros_like(Hh), "Hh": np.zeros_like(G), "s": np.zeros_like(S)}
seen = {k: np.zeros(G.shape[:2], bool) for k in mine}
for line in subprocess.run([dump], check=True, capture_output=True, text=True).stdout.splitlines():
    kind, i, j, *v = line.split()
    i, j, v = int(i), int(j), np.array([float(x) for x in v])
    mine[kind][i, j] = v.reshape(2, 2) if kind == "H" else v
    seen[kind][i, j] = True
expected = {"g": G, "H": Hh, "Hh": np.einsum("ijab,b->ija", Hh, hvec), "s": S}
ok = True
for kind, ref_arr in expected.items():
    support = np.abs(ref_arr).reshape(N, N, -1).max(axis=2) > 0
    missing = support & ~seen[kind]
    err = np.abs(mine[kind] - ref_arr).max() / np.abs(ref_arr).max()
    print(f"{kind:2s}: {seen[kind].sum()} weights, max |engine - numpy| / max |numpy| = {err:.2e}, "
          f"missing {missing.sum()}")
    ok &= err < 1e-12 and missing.sum() == 0
sys.exit(0 if ok else 1)
