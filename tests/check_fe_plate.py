"""The committed CalculiX reference of the oscillating plate (docs/fe/oscillating_plate, written
by tools/fe_reference; no CalculiX needed here): it was made from the scene file's current keys,
every mesh ran to the end, its tip_uy history is sampled at the scene's output interval, and the
period of every mesh's history, measured as the engine measures it (first to last downward zero
crossing of tip_uy), is within 1% of the analytic thin-plate period computed from the scene's keys.

Usage: check_fe_plate.py REPOSITORY_ROOT
"""
import csv
import json
import math
import os
import sys
import tomllib

root = sys.argv[1]
scene_path = os.path.join(root, "scenes", "oscillating_plate.toml")
fe = os.path.join(root, "docs", "fe", "oscillating_plate")
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)


scene = tomllib.load(open(scene_path, "rb"))
plate, mat = scene["plate"], scene["material"]
L, H = plate.get("length", 0.2), plate.get("thickness", 0.02)
K, mu, rho = mat["bulk_modulus"], mat["shear_modulus"], mat["density"]
E = 9 * K * mu / (3 * K + mu)
nu = (3 * K - 2 * mu) / (2 * (3 * K + mu))
k = 1.875 / L
analytic = 2 * math.pi / math.sqrt(E * H * H * k ** 4 / (12 * rho * (1 - nu * nu)))
every = scene.get("output", {}).get("every", scene["scene"]["end_time"] / 100)

summary = json.load(open(os.path.join(fe, "summary.json")))
keys = summary["scene_keys"]
for name, value in (("length", L), ("thickness", H), ("kappa", K), ("mu", mu), ("rho", rho),
                    ("vf", plate.get("vf", 0.01)), ("end_time", scene["scene"]["end_time"])):
    check(math.isclose(keys[name], value, rel_tol=1e-12),
          f"summary.json was made with {name} = {keys[name]}, the scene has {value}: rerun tools/fe_reference")
meshes = [m for m in ("coarse", "medium", "fine") if m in summary["meshes"]]
check(len(meshes) >= 2, f"at least two meshes expected, got {meshes}")
periods = {}
for m in meshes:
    info = summary["meshes"][m]
    check(info["status"] == "completed", f"{m}: ccx status {info['status']}")
    rows = list(csv.DictReader(open(os.path.join(fe, m + ".csv"))))
    t = [float(r["time"]) for r in rows]
    u = [float(r["tip_uy"]) for r in rows]
    check(abs(t[-1] - scene["scene"]["end_time"]) < 1e-9, f"{m}: history ends at {t[-1]}")
    check(all(abs((b - a) - every) < 1e-9 for a, b in zip(t, t[1:])), f"{m}: rows not {every} s apart")
    down = [t[i - 1] + (t[i] - t[i - 1]) * u[i - 1] / (u[i - 1] - u[i])
            for i in range(1, len(u)) if u[i - 1] > 0.0 >= u[i]]
    check(len(down) >= 2, f"{m}: {len(down)} downward zero crossings")
    if len(down) >= 2:
        p = (down[-1] - down[0]) / (len(down) - 1)
        periods[m] = p
        check(abs(p / analytic - 1) < 0.01, f"{m}: FE period {p:.6f} s is {100 * (p / analytic - 1):+.3f}% "
                                            f"from the analytic {analytic:.6f} s (limit 1%)")
        rec = info["measures"]["period"]
        check(math.isclose(p, rec, rel_tol=1e-9), f"{m}: summary.json's period {rec} is not the CSV's {p}")
for m, p in periods.items():
    print(f"{m}: FE period {p:.6f} s, analytic {analytic:.6f} s, {100 * (p / analytic - 1):+.3f}%")
if failures:
    print("\n".join("FAIL: " + f for f in failures))
    sys.exit(1)
print("ok")
