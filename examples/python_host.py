#!/usr/bin/env python3
"""A Python host of ulsph using only the standard library: ctypes on libulsph_c.so (ulsph.h).

It builds the bending cylinder of a scene file from its own arrays (the lattice the scene's
builder lays out), creates a solver from them with the scene's [discretization], [material] and
[formulation] sections as the options text, steps it to the scene's end time, reads the positions,
and checks the tip displacement and the energies against history.csv of the command line's run
of the same scene (`ulsph run SCENE --set ...`), to the 12 digits history.csv keeps.

    python_host.py LIBULSPH_C ULSPH SCENE OUT_DIR [section.key=value ...]
"""
import csv
import ctypes
import math
import subprocess
import sys
import tomllib
from pathlib import Path

c_double_p = ctypes.POINTER(ctypes.c_double)


def load(path):
    """libulsph_c.so with the prototypes of ulsph.h that this host uses."""
    lib = ctypes.CDLL(str(path))
    lib.ulsph_create.restype = ctypes.c_void_p
    lib.ulsph_create.argtypes = [ctypes.c_int, ctypes.c_long, c_double_p, c_double_p, c_double_p,
                                 ctypes.c_char_p, ctypes.c_int]
    lib.ulsph_last_error.restype = ctypes.c_char_p
    lib.ulsph_last_error.argtypes = []
    lib.ulsph_fix.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_long), ctypes.c_long]
    lib.ulsph_advance_to.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.ulsph_time.restype = ctypes.c_double
    lib.ulsph_time.argtypes = [ctypes.c_void_p]
    lib.ulsph_count.restype = ctypes.c_long
    lib.ulsph_count.argtypes = [ctypes.c_void_p]
    lib.ulsph_read.argtypes = [ctypes.c_void_p, ctypes.c_char_p, c_double_p, ctypes.c_long]
    lib.ulsph_energies.argtypes = [ctypes.c_void_p, c_double_p, c_double_p]
    lib.ulsph_destroy.argtypes = [ctypes.c_void_p]
    return lib


def check(lib, status, what):
    if status != 0:
        sys.exit(f"python_host: {what} failed with status {status}: {lib.ulsph_last_error().decode()}")


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v + '"'
    return repr(v)


def cylinder(scene):
    """The bending cylinder's lattice, as the scene's builder lays it out (io/src/scenes.cpp)."""
    dx = scene["discretization"]["spacing"]
    cyl = scene.get("cylinder", {})
    R, L = cyl.get("radius", 0.32), cyl.get("length", 3.24)
    v0, fixed_layers = cyl.get("velocity", 1.88), cyl.get("fixed_layers", 1)
    nr, nz = math.ceil(R / dx), int(math.floor(L / dx + 0.5))
    x, v, volume, fixed = [], [], [], []
    for k in range(nz):
        for j in range(-nr, nr + 1):
            for i in range(-nr, nr + 1):
                px, py = i * dx, j * dx
                if px * px + py * py >= R * R * (1.0 - 1e-12):
                    continue
                if k < fixed_layers:
                    fixed.append(len(volume))
                x += [px, py, (k + 0.5) * dx]
                v += [0.0 if k < fixed_layers else v0, 0.0, 0.0]
                volume.append(dx * dx * dx)
    # The tip probe: the particle nearest (0, 0, L), the lowest index on ties.
    tip = min(range(len(volume)), key=lambda p: (x[3 * p] ** 2 + x[3 * p + 1] ** 2 + (x[3 * p + 2] - L) ** 2, p))
    return x, v, volume, fixed, tip


def main():
    lib_path, cli, scene_file, out = sys.argv[1:5]
    overrides = sys.argv[5:]
    scene = tomllib.loads(Path(scene_file).read_text())
    for o in overrides:  # the same --set values, read as TOML, as the command line does
        key, value = o.split("=", 1)
        section, name = key.split(".")
        scene.setdefault(section, {})[name] = tomllib.loads("v = " + value)["v"]
    end_time = scene["scene"]["end_time"]

    # The command line's run of the scene.
    cmd = [cli, "run", scene_file, "--threads", "2", "--progress", "off", "--out", out]
    for o in overrides:
        cmd += ["--set", o]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    with open(Path(out) / "history.csv") as f:
        last = list(csv.DictReader(f))[-1]

    # The same scene from the host's arrays.
    lib = load(lib_path)
    x, v, volume, fixed, tip = cylinder(scene)
    n = len(volume)
    options = "".join(f"[{s}]\n" + "".join(f"{k} = {toml_value(val)}\n" for k, val in scene[s].items())
                      for s in ("discretization", "material", "formulation") if s in scene)
    arr = lambda values: (ctypes.c_double * len(values))(*values)
    solver = lib.ulsph_create(3, n, arr(x), arr(v), arr(volume), options.encode(), 1)
    if not solver:
        sys.exit("python_host: ulsph_create failed: " + lib.ulsph_last_error().decode())
    try:
        check(lib, lib.ulsph_fix(solver, (ctypes.c_long * len(fixed))(*fixed), len(fixed)), "ulsph_fix")
        check(lib, lib.ulsph_advance_to(solver, end_time), "ulsph_advance_to")
        positions = (ctypes.c_double * (3 * n))()
        check(lib, lib.ulsph_read(solver, b"position", positions, 3 * n), "ulsph_read")
        kinetic, strain = ctypes.c_double(), ctypes.c_double()
        check(lib, lib.ulsph_energies(solver, ctypes.byref(kinetic), ctypes.byref(strain)), "ulsph_energies")
        t = lib.ulsph_time(solver)
    finally:
        lib.ulsph_destroy(solver)

    ours = {"time": t, "tip_ux": positions[3 * tip] - x[3 * tip], "kinetic_energy": kinetic.value,
            "strain_energy": strain.value}
    worst = 0.0
    for key, value in ours.items():
        cli_value = float(last[key])
        difference = abs(value - cli_value) / max(abs(cli_value), 1e-300)
        worst = max(worst, difference)
        print(f"python_host: {key}: ctypes {value:.12g}, command line {cli_value:.12g}, relative difference {difference:.1e}")
    print(f"python_host: {n} particles from Python lists, {len(fixed)} fixed; largest relative difference "
          f"{worst:.1e} (history.csv keeps 12 digits; tolerance 1e-10)")
    sys.exit(0 if worst < 1e-10 else 1)


if __name__ == "__main__":
    main()
