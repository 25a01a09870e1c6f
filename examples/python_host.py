#!/usr/bin/env python3
"""A Python host of ulsph using only the standard library: ctypes on libulsph_c.so (ulsph.h).

It builds the bending cylinder of a scene file from its own arrays (the lattice the scene's
builder lays out), creates a solver from them with the scene's [discretization], [material] and
[formulation] sections as the options text, steps it to the scene's end time, reads the positions,
and checks the tip displacement and the energies against history.csv of the command line's run
of the same scene (`ulsph run SCENE --set ...`), to the 12 digits history.csv keeps.

With --mpi, under the MPI launcher (mpi4py, Debian python3-mpi4py), the same cylinder on several
ranks through libulsph_c_mpi.so (ulsph_mpi.h): each rank passes its own particles (a slice of the
lattice, odd ranks in reverse order) with the communicator as comm.py2f(), and checks that its
positions and velocities and the energies are bitwise those of a one-process run (libulsph_c.so)
on the ranks' particles concatenated in rank order. Without mpi4py it says so and skips that run.

    python_host.py LIBULSPH_C ULSPH SCENE OUT_DIR [section.key=value ...]
    mpiexec -n 2 python_host.py --mpi LIBULSPH_C LIBULSPH_C_MPI SCENE [section.key=value ...]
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


def load_mpi(path):
    """libulsph_c_mpi.so with the prototypes of ulsph_mpi.h that this host uses (MPI_Fint: int)."""
    lib = ctypes.CDLL(str(path))
    lib.ulsph_mpi_create.restype = ctypes.c_void_p
    lib.ulsph_mpi_create.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_long, c_double_p, c_double_p, c_double_p,
                                     ctypes.POINTER(ctypes.c_long), ctypes.c_long, ctypes.c_char_p, ctypes.c_int]
    lib.ulsph_mpi_last_error.restype = ctypes.c_char_p
    lib.ulsph_mpi_last_error.argtypes = []
    lib.ulsph_mpi_advance_to.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.ulsph_mpi_time.restype = ctypes.c_double
    lib.ulsph_mpi_time.argtypes = [ctypes.c_void_p]
    lib.ulsph_mpi_count.restype = ctypes.c_long
    lib.ulsph_mpi_count.argtypes = [ctypes.c_void_p]
    lib.ulsph_mpi_read.argtypes = [ctypes.c_void_p, ctypes.c_char_p, c_double_p, ctypes.c_long]
    lib.ulsph_mpi_energies.argtypes = [ctypes.c_void_p, c_double_p, c_double_p]
    lib.ulsph_mpi_destroy.argtypes = [ctypes.c_void_p]
    return lib


def check(lib, status, what, last_error="ulsph_last_error"):
    if status != 0:
        sys.exit(f"python_host: {what} failed with status {status}: {getattr(lib, last_error)().decode()}")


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


def load_scene(scene_file, overrides):
    scene = tomllib.loads(Path(scene_file).read_text())
    for o in overrides:  # the same --set values, read as TOML, as the command line does
        key, value = o.split("=", 1)
        section, name = key.split(".")
        scene.setdefault(section, {})[name] = tomllib.loads("v = " + value)["v"]
    return scene


def options_of(scene):
    """The scene's [discretization], [material] and [formulation] sections as the options text."""
    return "".join(f"[{s}]\n" + "".join(f"{k} = {toml_value(val)}\n" for k, val in scene[s].items())
                   for s in ("discretization", "material", "formulation") if s in scene)


def array(values):
    return (ctypes.c_double * len(values))(*values)


def main_mpi(lib_path, lib_mpi_path, scene_file, overrides):
    """The two-rank run (or more ranks): each rank's own particles against one process, bitwise."""
    try:
        from mpi4py import MPI
    except ImportError:
        print("python_host: mpi4py is not available (Debian: python3-mpi4py): skipping the two-rank run")
        return 0
    comm = MPI.COMM_WORLD
    rank, ranks = comm.Get_rank(), comm.Get_size()
    if ranks < 2:
        sys.exit("python_host: --mpi runs on 2 or more ranks (mpiexec -n 2 python3 python_host.py --mpi ...)")
    scene = load_scene(scene_file, overrides)
    x, v, volume, fixed, _ = cylinder(scene)
    n = len(volume)
    # The whole body the ranks make: rank by rank, each its slice of the lattice (odd ranks reversed).
    order, begin = [], 0
    for r in range(ranks):
        part = list(range(r * n // ranks, (r + 1) * n // ranks))
        if r == rank:
            begin = len(order)
        order += part[::-1] if r % 2 else part
    end = begin + (rank + 1) * n // ranks - rank * n // ranks
    place = {p: k for k, p in enumerate(order)}
    wx = [x[3 * p + a] for p in order for a in range(3)]
    wv = [v[3 * p + a] for p in order for a in range(3)]
    wvol = [volume[p] for p in order]
    wfixed = sorted(place[p] for p in fixed)
    mine_fixed = [k - begin for k in wfixed if begin <= k < end]
    options = options_of(scene).encode()
    end_time = scene["scene"]["end_time"]

    lib, lib_mpi = load(lib_path), load_mpi(lib_mpi_path)
    many = lib_mpi.ulsph_mpi_create(comm.py2f(), 3, end - begin, array(wx[3 * begin:3 * end]),
                                    array(wv[3 * begin:3 * end]), array(wvol[begin:end]),
                                    (ctypes.c_long * max(len(mine_fixed), 1))(*mine_fixed), len(mine_fixed),
                                    options, 1)
    if not many:
        sys.exit(f"python_host: rank {rank}: ulsph_mpi_create failed: {lib_mpi.ulsph_mpi_last_error().decode()}")
    one = lib.ulsph_create(3, n, array(wx), array(wv), array(wvol), options, 1)
    if not one:
        sys.exit("python_host: ulsph_create failed: " + lib.ulsph_last_error().decode())
    ok = True
    try:
        check(lib, lib.ulsph_fix(one, (ctypes.c_long * len(wfixed))(*wfixed), len(wfixed)), "ulsph_fix")
        check(lib_mpi, lib_mpi.ulsph_mpi_advance_to(many, end_time), "ulsph_mpi_advance_to", "ulsph_mpi_last_error")
        check(lib, lib.ulsph_advance_to(one, end_time), "ulsph_advance_to")
        for name in (b"position", b"velocity"):
            ours, all_ = (ctypes.c_double * (3 * (end - begin)))(), (ctypes.c_double * (3 * n))()
            check(lib_mpi, lib_mpi.ulsph_mpi_read(many, name, ours, len(ours)), "ulsph_mpi_read", "ulsph_mpi_last_error")
            check(lib, lib.ulsph_read(one, name, all_, len(all_)), "ulsph_read")
            same = comm.allreduce(bytes(ours) == bytes(all_)[3 * 8 * begin:3 * 8 * end], op=MPI.LAND)
            ok = ok and same
            if rank == 0:
                print(f"python_host: {'ok' if same else 'FAIL'}: {name.decode()} of each rank's own particles is "
                      "bitwise the one-process run's")
        e1 = [ctypes.c_double(), ctypes.c_double()]
        e2 = [ctypes.c_double(), ctypes.c_double()]
        check(lib_mpi, lib_mpi.ulsph_mpi_energies(many, *map(ctypes.byref, e2)), "ulsph_mpi_energies",
              "ulsph_mpi_last_error")
        check(lib, lib.ulsph_energies(one, *map(ctypes.byref, e1)), "ulsph_energies")
        same = [a.value for a in e1] == [b.value for b in e2] and lib.ulsph_time(one) == lib_mpi.ulsph_mpi_time(many)
        same = comm.allreduce(same, op=MPI.LAND)
        ok = ok and same
        if rank == 0:
            print(f"python_host: {'ok' if same else 'FAIL'}: the energies (kinetic {e2[0].value:.12g} J, strain "
                  f"{e2[1].value:.12g} J) and the clock (t = {lib_mpi.ulsph_mpi_time(many):.6g} s) are one process's")
            print(f"python_host: {ranks} ranks, {n} particles ({end - begin} on rank 0, comm.py2f() = {comm.py2f()}), "
                  f"{'bitwise one process' if ok else 'NOT one process'}")
    finally:
        lib.ulsph_destroy(one)
        lib_mpi.ulsph_mpi_destroy(many)  # collective
    return 0 if ok else 1


def main():
    if sys.argv[1:2] == ["--mpi"]:
        sys.exit(main_mpi(*sys.argv[2:5], sys.argv[5:]))
    lib_path, cli, scene_file, out = sys.argv[1:5]
    overrides = sys.argv[5:]
    scene = load_scene(scene_file, overrides)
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
    options = options_of(scene)
    solver = lib.ulsph_create(3, n, array(x), array(v), array(volume), options.encode(), 1)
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
