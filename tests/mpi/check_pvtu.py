"""A distributed run's frames, read by VTK's own readers (python3-vtk9), are the one-process
frames: the .pvd lists one .pvtu per frame at the same times, each .pvtu follows VTK's
PUnstructuredGrid layout (PPointData with every array's type and components, PPoints, one Piece
per rank, its Source relative to the .pvtu), vtkXMLPUnstructuredGridReader reads it with the
one-process frame's arrays, and after ordering both by the body index `id` every point and array
is bitwise the one-process frame's (read by vtkXMLUnstructuredGridReader). Each piece read alone
holds only its rank's particles.

Usage: check_pvtu.py ONE_PROCESS_DIR DISTRIBUTED_DIR RANKS"""
import os
import sys
import xml.etree.ElementTree as ET

import numpy as np
import vtk
from vtk.util.numpy_support import vtk_to_numpy

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools"))
import vtu  # noqa: E402

one, many, ranks = sys.argv[1], sys.argv[2], int(sys.argv[3])
TYPES = {vtk.VTK_FLOAT: "Float32", vtk.VTK_DOUBLE: "Float64", vtk.VTK_LONG_LONG: "Int64", vtk.VTK_LONG: "Int64",
         vtk.VTK_ID_TYPE: "Int64", vtk.VTK_INT: "Int32", vtk.VTK_UNSIGNED_CHAR: "UInt8"}


def pvd(d):
    pvds = [f for f in os.listdir(d) if f.endswith(".pvd")]
    assert len(pvds) == 1, (d, pvds)
    return vtu.index(os.path.join(d, pvds[0]))


def grid_arrays(reader, path):
    """Points and point arrays of what a VTK reader read, by name: {name: (VTK type name, components, values)}."""
    reader.SetFileName(path)
    reader.Update()
    assert reader.GetErrorCode() == 0, (path, reader.GetErrorCode())
    g = reader.GetOutput()
    out = {"points": ("Float32", 3, vtk_to_numpy(g.GetPoints().GetData()))}
    pd = g.GetPointData()
    for k in range(pd.GetNumberOfArrays()):
        a = pd.GetArray(k)
        out[a.GetName()] = (TYPES.get(a.GetDataType(), str(a.GetDataType())), a.GetNumberOfComponents(),
                            vtk_to_numpy(a))
    return g, out


def by_id(arrays):
    order = np.argsort(arrays["id"][2], kind="stable")
    return {k: (t, c, v[order]) for k, (t, c, v) in arrays.items()}


frames1, framesN = pvd(one), pvd(many)
assert len(frames1) == len(framesN) >= 1, (len(frames1), len(framesN))
for (t1, f1), (tN, fN) in zip(frames1, framesN):
    assert t1 == tN, (f1, t1, fN, tN)
    assert f1.endswith(".vtu") and fN == f1[:-len(".vtu")] + ".pvtu", (f1, fN)
    path = os.path.join(many, fN)
    # The layout ParaView expects.
    root = ET.parse(path).getroot()
    assert root.get("type") == "PUnstructuredGrid", root.get("type")
    pug = root.find("PUnstructuredGrid")
    assert pug is not None and pug.get("GhostLevel") == "0"
    ppoints = pug.findall("PPoints/PDataArray")
    assert len(ppoints) == 1 and ppoints[0].get("NumberOfComponents") == "3", path
    declared = {a.get("Name"): (a.get("type"), int(a.get("NumberOfComponents", "1"))) for a in pug.find("PPointData")}
    sources = [p.get("Source") for p in pug.findall("Piece")]
    assert len(sources) == ranks, (path, sources)
    for s in sources:
        assert not os.path.isabs(s) and os.path.dirname(s) == "" and os.path.isfile(os.path.join(os.path.dirname(path), s)), s

    g1, a1 = grid_arrays(vtk.vtkXMLUnstructuredGridReader(), os.path.join(one, f1))
    gN, aN = grid_arrays(vtk.vtkXMLPUnstructuredGridReader(), path)
    assert gN.GetNumberOfPoints() == g1.GetNumberOfPoints() > 0, (gN.GetNumberOfPoints(), g1.GetNumberOfPoints())
    assert gN.GetNumberOfCells() == g1.GetNumberOfCells(), (gN.GetNumberOfCells(), g1.GetNumberOfCells())
    assert sorted(aN) == sorted(a1), (sorted(aN), sorted(a1))
    assert declared == {k: (t, c) for k, (t, c, _) in a1.items() if k != "points"}, (declared, a1.keys())
    s1, sN = by_id(a1), by_id(aN)
    assert np.array_equal(s1["id"][2], np.arange(g1.GetNumberOfPoints())), "ids are not the body's indices"
    for name, (t, c, v) in s1.items():
        tN_, cN, vN = sN[name]
        assert (tN_, cN) == (t, c) and vN.dtype == v.dtype, (name, tN_, cN, t, c)
        # Bitwise: the same bytes, NaN included.
        assert vN.tobytes() == v.tobytes(), (path, name)
    # Each piece alone: its rank's particles, together every particle once.
    ids = []
    for s in sources:
        _, p = grid_arrays(vtk.vtkXMLUnstructuredGridReader(), os.path.join(os.path.dirname(path), s))
        assert p["id"][2].size > 0, (s, "an empty piece")
        ids.append(p["id"][2])
    allids = np.concatenate(ids)
    assert allids.size == g1.GetNumberOfPoints() and np.unique(allids).size == allids.size, path
    # The time the pieces carry (VTK's TimeValue field data).
    tv = gN.GetFieldData().GetArray("TimeValue")
    assert tv is not None and abs(tv.GetValue(0) - t1) <= 1e-9 * max(1.0, t1), (path, t1)
print(f"VTK {vtk.vtkVersion.GetVTKVersion()}: {len(framesN)} .pvtu frames of {ranks} pieces, "
      f"{len(aN) - 1} point arrays each, bitwise the one-process frames after ordering by id")
