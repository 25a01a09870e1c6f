"""Opens a run's frames with VTK's own reader (python3-vtk9) and checks that every array VTK
reads equals what tools/vtu.py decodes, and that the frames carry the run's time values."""
import os
import sys

import numpy as np
import vtk
from vtk.util.numpy_support import vtk_to_numpy

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tools"))
import vtu  # noqa: E402

out = sys.argv[1]
pvds = [f for f in os.listdir(out) if f.endswith(".pvd")]
assert len(pvds) == 1, pvds
frames = vtu.index(os.path.join(out, pvds[0]))
assert len(frames) >= 2, frames
for t, rel in frames:
    path = os.path.join(out, rel)
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(path)
    reader.Update()
    assert reader.GetErrorCode() == 0, (path, reader.GetErrorCode())
    grid = reader.GetOutput()
    mine = vtu.read(path)
    assert grid.GetNumberOfPoints() == mine["n"] > 0, (grid.GetNumberOfPoints(), mine["n"])
    assert grid.GetNumberOfCells() == mine["n"]
    assert np.array_equal(vtk_to_numpy(grid.GetPoints().GetData()), mine["points"]), path
    pd = grid.GetPointData()
    names = sorted(pd.GetArrayName(k) for k in range(pd.GetNumberOfArrays()))
    expected = sorted(k for k in mine if k not in ("n", "time", "points"))
    assert names == expected, (names, expected)
    for name in names:
        assert np.array_equal(vtk_to_numpy(pd.GetArray(name)), mine[name]), (path, name)
    tv = grid.GetFieldData().GetArray("TimeValue")
    assert tv is not None and abs(tv.GetValue(0) - t) <= 1e-9 * max(1.0, t), (path, t)
print(f"VTK {vtk.vtkVersion.GetVTKVersion()} reads {len(frames)} frames, {len(names)} point arrays each, "
      "identical to tools/vtu.py")
