"""Reads the VTU frames and .pvd index that ulsph writes (inline base64 binary, UInt64 headers).

    import vtu; frame = vtu.read("out/bending_cylinder/frames/bending_cylinder_00010.vtu")
    frame["points"], frame["displacement"], frame["time"]
"""
import base64
import xml.etree.ElementTree as ET

import numpy as np

_TYPES = {"Float32": np.float32, "Float64": np.float64, "Int32": np.int32, "Int64": np.int64, "UInt8": np.uint8}


def _decode(text, dtype):
    text = "".join(text.split())
    header = np.frombuffer(base64.b64decode(text[:12]), dtype=np.uint64)[0]
    data = base64.b64decode(text[12:])
    if len(data) != header:
        raise ValueError(f"array of {len(data)} bytes, header says {header}")
    return np.frombuffer(data, dtype=dtype)


def read(path):
    """Returns a dict: points (n x 3), time, and every point-data array (n or n x k)."""
    root = ET.parse(path).getroot()
    piece = root.find("UnstructuredGrid/Piece")
    n = int(piece.get("NumberOfPoints"))
    out = {"n": n}
    tv = root.find("UnstructuredGrid/Piece/FieldData/DataArray[@Name='TimeValue']")
    out["time"] = float(tv.text) if tv is not None else None
    pts = piece.find("Points/DataArray")
    out["points"] = _decode(pts.text, _TYPES[pts.get("type")]).reshape(n, 3)
    for arr in piece.find("PointData"):
        k = int(arr.get("NumberOfComponents", "1"))
        values = _decode(arr.text, _TYPES[arr.get("type")])
        out[arr.get("Name")] = values.reshape(n, k) if k > 1 else values
        if len(values) != n * k:
            raise ValueError(f"{path}: {arr.get('Name')} has {len(values)} values, expected {n * k}")
    return out


def index(pvd_path):
    """[(time, frame path relative to the .pvd's folder)] from a .pvd collection."""
    root = ET.parse(pvd_path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]
