"""What the tools share about the finite-element references of tools/fe_reference: the scene
keys its models read (load_scene, with the engine's defaults of each scene kind) and the committed
reference of a scene under docs/fe (committed_reference), as tools/study and tools/results
compare with it.
"""
import json
import os
import tomllib

import numpy as np

import runlib

ROOT = runlib.ROOT


class SceneError(Exception):
    pass


# The defaults of the engine's scene reader (io/src/scene.cpp, scene_kinds()).
DEFAULTS = {
    "oscillating_plate": ("plate", {"length": 0.2, "thickness": 0.02, "clamp_length": 0.04, "vf": 0.01}),
    "bending_cylinder": ("cylinder", {"radius": 0.32, "length": 3.24, "velocity": 1.88, "fixed_layers": 1}),
    "rubber_ring": ("ring", {"outer_radius": 0.04, "inner_radius": 0.03, "velocity": 0.59, "gap": 0.001}),
    "punch": ("punch", {"width": 0.03, "height": 0.01, "half_width": 0.005, "corner_radius": 0.0005, "speed": 1.0,
                        "stroke": 0.005, "symmetry_planes": 2}),
}
UNSUPPORTED = {
    "twisting_column": "the twisting column has no FE model yet",
}


def load_scene(path, overrides=()):
    """The scene's keys the FE model uses, checked: a dict with kind, name, end_time, every,
    spacing, rho, mu, kappa and the kind's parameters. overrides: "section.key=value" strings
    (numbers), as `ulsph run --set`."""
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as e:
        raise SceneError(f"{path}: cannot read the scene file ({e.strerror})")
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{path}: TOML syntax error: {e}")
    for o in overrides:
        key, eq, value = o.partition("=")
        section, dot, name = key.partition(".")
        if not eq or not dot or not section or not name:
            raise SceneError(f"--set {o}: expected section.key=value")
        try:
            doc.setdefault(section, {})[name] = float(value)
        except ValueError:
            doc.setdefault(section, {})[name] = value

    def get(section, key, default=None, required=False):
        v = doc.get(section, {}).get(key, default)
        if required and v is None:
            raise SceneError(f"{path}: key '{section}.{key}' is missing")
        return v

    kind = get("scene", "kind", required=True)
    if kind in UNSUPPORTED:
        raise SceneError(f"{path}: key 'scene.kind': \"{kind}\": {UNSUPPORTED[kind]}")
    if kind not in DEFAULTS:
        raise SceneError(f"{path}: key 'scene.kind': unknown kind \"{kind}\"")
    model = get("material", "model", "neo_hookean")
    if model != "neo_hookean":
        raise SceneError(f"{path}: key 'material.model': \"{model}\": the FE model has only the nearly "
                         "incompressible neo-Hookean law (ccx *HYPERELASTIC, NEO HOOKE)")
    for key in ("dt",):
        if get("discretization", key) is not None:
            pass  # the SPH time step: not the FE increment
    s = {"file": os.path.relpath(os.path.abspath(path), ROOT) if os.path.abspath(path).startswith(ROOT)
         else path, "kind": kind, "name": get("scene", "name", os.path.splitext(os.path.basename(path))[0]),
         "end_time": float(get("scene", "end_time", required=True)),
         "spacing": float(get("discretization", "spacing", required=True)),
         "rho": float(get("material", "density", required=True)),
         "mu": float(get("material", "shear_modulus", required=True)),
         "kappa": float(get("material", "bulk_modulus", required=True))}
    s["every"] = float(get("output", "every", s["end_time"] / 100.0))
    section, defaults = DEFAULTS[kind]
    for k, d in defaults.items():
        s[k] = float(get(section, k, d))
    for k in doc.get(section, {}):
        if k not in defaults:
            raise SceneError(f"{path}: key '{section}.{k}': not a key of scene kind \"{kind}\"")
    for k in ("end_time", "every", "spacing", "rho", "mu", "kappa"):
        if not s[k] > 0:
            raise SceneError(f"{path}: a positive number is needed for {k}, got {s[k]}")
    return s


def committed_reference(path, sets, probe=None):
    """The committed CalculiX reference of the scene file `path` (docs/fe/<scene name>/, written by
    tools/fe_reference) when it was made from the same physical keys as runs with the overrides
    `sets`: (m, text), m = {"status", "message", "summary", "history", "x", "y"} with x, y the
    time and the probe column (the punch: depth in mm and |punch_fy|), from the finest mesh that
    reached the scene's end time (else the one that went furthest); or (None, why not)."""
    try:
        keys = load_scene(path, [o for o in sets if o.split("=", 1)[0].split(".")[0] not in
                                 ("discretization", "formulation", "output")])
    except SceneError as e:
        return None, f"no FE model of this scene ({e})"
    folder = os.path.join(runlib.ROOT, "docs", "fe", keys["name"])
    if not os.path.exists(os.path.join(folder, "summary.json")):
        return None, f"no committed FE reference in {runlib.shown_path(folder)}"
    summary = json.load(open(os.path.join(folder, "summary.json")))
    # The SPH spacing, the output interval and the file's name do not change the FE problem.
    physical = lambda k: {key: v for key, v in k.items() if key not in ("spacing", "every", "file", "name")}
    if physical(summary.get("scene_keys", {})) != physical(keys):
        return None, "the committed FE reference was made with other scene keys"
    meshes = [(k, v) for k, v in summary["meshes"].items() if v.get("reached_time")]
    if not meshes:
        return None, "no FE mesh ran"
    order = {"coarse": 0, "medium": 1, "fine": 2}
    whole = [mv for mv in meshes if mv[1]["reached_time"] >= keys["end_time"] - 1e-9]
    mesh, info = max(whole or meshes, key=lambda mv: (order.get(mv[0], -1) if whole else mv[1]["reached_time"]))
    h = runlib.read_history(os.path.join(folder, mesh + ".csv"))
    m = {"status": "completed", "message": "", "summary": None, "history": h}
    if keys["kind"] == "punch":
        m["x"], m["y"] = h["punch_depth"] * 1e3, np.abs(h["punch_fy"])
    else:
        m["x"], m["y"] = h["time"], h[probe]
    span = f"to {info['reached_time']:g} s" + ("" if whole else f" of {keys['end_time']:g} (the finest meshes stopped earlier)")
    return m, (f"CalculiX (`{runlib.shown_path(folder)}/{mesh}.csv`: the {mesh} mesh, {info.get('elements')} "
               f"{info.get('element', '')} elements, {span}; tools/fe_reference)")
