"""The FE punch of tools/fe_reference is frictionless: the rigid strip has nodes of its own.

    check_fe_punch.py REPOSITORY_ROOT deck OUT_DIR    the model and its deck (no CalculiX needed): no node
        of the block is in the punch's node set (NPUNCH, the nodes driven down) or in its master surface,
        the strip's flat face lies on the block's top (coincident, distinct nodes: the two touch), the
        contact pair is frictionless (no *FRICTION) and the heavy free element is a part of its own
    check_fe_punch.py REPOSITORY_ROOT slide OUT_DIR   with ccx (skips, saying so, when ccx is missing): a
        short static deck (the coarse mesh, 0.3 mm of stroke, seconds) run by ccx; the block's top nodes under the
        punch's flat face slide outward (u_x > 0 away from the symmetry plane) and go down with the punch
        (u_y within 10% of the depth): bonded nodes would have u_x = 0.
"""
import math
import os
import re
import shutil
import subprocess
import sys
from importlib.machinery import SourceFileLoader

root, what, out = sys.argv[1:4]
fe = SourceFileLoader("fe_reference", os.path.join(root, "tools", "fe_reference")).load_module()
failures = []


def check(cond, msg):
    if not cond:
        failures.append(msg)


def finish():
    if failures:
        print("\n".join("FAIL: " + f for f in failures))
        sys.exit(1)
    print("ok")
    sys.exit(0)


s = fe.load_scene(os.path.join(root, "scenes", "punch.toml"))
shutil.rmtree(out, ignore_errors=True)
os.makedirs(out)

if what == "deck":
    model = fe.punch_model(s, "coarse")
    x = model["mesh"].x
    block, punch = set(int(n) for n in model["block_nodes"]), set(int(n) for n in model["punch_nodes"])
    shared = block & punch
    check(not shared, f"{len(shared)} nodes belong to both the block and the punch strip (bonded), e.g. "
                      f"{sorted(shared)[:5]}")
    tol = 1e-9 * s["width"]
    flat = [n for n in punch if abs(x[n, 1] - s["height"]) < tol]
    top = {tuple(round(c / tol) for c in x[n]) for n in block if abs(x[n, 1] - s["height"]) < tol}
    on_top = [n for n in flat if tuple(round(c / tol) for c in x[n]) in top]
    check(len(flat) > 3 and len(on_top) == len(flat),
          f"the strip's flat face ({len(flat)} nodes at y = H) should lie on block top nodes ({len(on_top)} do)")
    check(len(model["top_nodes"]) > 3 and set(model["top_nodes"]) <= block, "the NTOP probe nodes are block nodes")
    master = {int(model["mesh"].elements[k][j]) for k, f in model["contact"]["master"] for j in fe.FACES[f]}
    check(master <= punch and not master & block, "the master surface's corner nodes are the strip's own")
    heavy = {int(n) for n in model["mesh"].elements[model["heavy"][0]]}
    check(not heavy & (block | punch), "the heavy free element shares nodes with the block or the punch")
    deck = os.path.join(out, "punch_coarse.inp")
    fe.apply_options(s, model, "C3D20R", None, None)
    fe.write_deck(deck, s, model)
    text = open(deck).read()
    m = re.search(r"\*NSET, NSET=NPUNCH\n(.*?)\n\*", text, re.S)
    check(m is not None, "the deck has no node set NPUNCH")
    if m:
        ids = {int(v) - 1 for v in re.findall(r"\d+", m.group(1))}
        check(ids == punch, "NPUNCH is not the strip's node set")
        check(not ids & block, f"{len(ids & block)} block nodes are in the deck's NPUNCH")
    check("*CONTACT PAIR, INTERACTION=FRICTIONLESS, TYPE=SURFACE TO SURFACE" in text, "no surface-to-surface pair")
    check("*FRICTION" not in text, "the contact has friction")
    check(f"\n{fe.PUNCH_PENALTY:.6g}\n" in text, f"the penalty slope is not {fe.PUNCH_PENALTY:g}")
    print(f"coarse deck: {len(block)} block nodes, {len(punch)} strip nodes, none shared; {len(flat)} strip nodes "
          f"on the block's top; {len(model['top_nodes'])} top nodes printed (NTOP)")
    finish()

if shutil.which("ccx") is None:
    print("ccx not found: skipping the sliding check (tools/setup --fe installs CalculiX)")
    sys.exit(0)
h, end = fe.PUNCH_MESHES["coarse"], 0.0003
run_s = dict(s, end_time=end)
model = fe.punch_model(run_s, "coarse", h=h)
x = model["mesh"].x
tol = 1e-9 * s["width"]
flat = [n for n in model["punch_nodes"] if abs(x[n, 1] - s["height"]) < tol]
top = {tuple(round(c / tol) for c in x[n]) for n in model["top_nodes"]}
check(flat and all(tuple(round(c / tol) for c in x[n]) in top for n in flat if abs(x[n, 2]) < tol),
      "the strip's flat-face nodes do not lie on the block's top nodes: a bonded model would not show here")
model["static"] = True
fe.apply_options(s, model, "C3D20R", None, None)
fe.write_deck(os.path.join(out, "tiny.inp"), run_s, model)
env = dict(os.environ, OMP_NUM_THREADS="1", CCX_NPROC_EQUATION_SOLVER="1", CCX_NPROC_RESULTS="1")
r = subprocess.run(["ccx", "-i", "tiny"], cwd=out, env=env, capture_output=True, text=True, timeout=300)
check(r.returncode == 0 and "Job finished" in r.stdout, f"ccx failed: {r.stdout[-800:]}")
frames = fe.read_dat(os.path.join(out, "tiny.dat")) if os.path.exists(os.path.join(out, "tiny.dat")) else []
last = [f for f in frames if f[1]]
check(bool(last) and abs(last[-1][0] - end) < 1e-9, "no displacements at the end of the deck")
if last:
    t, u = last[-1][0], last[-1][1]
    depth = s["speed"] * t
    x = model["mesh"].x
    inner = [n for n in model["top_nodes"] if x[n, 0] > 0.5 * h and x[n, 0] < s["half_width"] - s["corner_radius"]]
    check(len(inner) >= 3, f"only {len(inner)} top nodes under the flat face")
    for n in inner:
        check(u[n][0] > 0, f"top node at x = {x[n, 0] * 1e3:.2f} mm: u_x = {u[n][0]:.3g} m, not outward")
        check(abs(u[n][1] + depth) < 0.1 * depth, f"top node at x = {x[n, 0] * 1e3:.2f} mm: u_y = {u[n][1]:.3g} m, "
                                                  f"the punch is {depth:.3g} m down")
    slide = max(u[n][0] for n in inner)
    print(f"static deck ({h * 1e3:g} mm elements, {depth * 1e3:g} mm of stroke): {len(inner)} top nodes under "
          f"the flat face, u_x from {min(u[n][0] for n in inner) * 1e6:.2f} to {slide * 1e6:.2f} um (outward), "
          f"u_y {min(u[n][1] for n in inner) * 1e6:.1f} to {max(u[n][1] for n in inner) * 1e6:.1f} um")
    check(slide > 1e-3 * depth, f"the largest slide {slide:.3g} m is below 0.1% of the depth")
finish()
