"""Reads the VTU frames and .pvd index that ulsph writes: zlib-compressed appended raw binary
(current), or inline base64 binary (frames of earlier versions); UInt64 headers. A distributed
run's .pvtu frame reads as its pieces concatenated in rank order (the one-process order).

    import vtu; frame = vtu.read("out/bending_cylinder/frames/bending_cylinder_00010.vtu")
    frame["points"], frame["displacement"], frame["time"]
"""
import os
import base64
import struct
import xml.etree.ElementTree as ET
import zlib

import numpy as np

_TYPES = {"Float32": np.float32, "Float64": np.float64, "Int32": np.int32, "Int64": np.int64, "UInt8": np.uint8}


def _decode_inline(text, dtype):
    text = "".join(text.split())
    header = np.frombuffer(base64.b64decode(text[:12]), dtype=np.uint64)[0]
    data = base64.b64decode(text[12:])
    if len(data) != header:
        raise ValueError(f"array of {len(data)} bytes, header says {header}")
    return np.frombuffer(data, dtype=dtype)


def _decode_appended(blob, offset, dtype, compressed):
    """One array of the raw appended section: a UInt64 byte count, or VTK's compression header
    (blocks, block size, partial last block size, compressed sizes) and zlib blocks."""
    if not compressed:
        (n,) = struct.unpack_from("<Q", blob, offset)
        start = offset + 8
        return np.frombuffer(blob[start:start + n], dtype=dtype)
    blocks, block, last = struct.unpack_from("<QQQ", blob, offset)
    sizes = struct.unpack_from(f"<{blocks}Q", blob, offset + 24)
    pos = offset + 24 + 8 * blocks
    parts = []
    for k, size in enumerate(sizes):
        raw = zlib.decompress(blob[pos:pos + size])
        expect = last if (k == blocks - 1 and last) else block
        if len(raw) != expect:
            raise ValueError(f"block {k} inflates to {len(raw)} bytes, header says {expect}")
        parts.append(raw)
        pos += size
    return np.frombuffer(b"".join(parts), dtype=dtype)


def read_pvtu(path):
    """A .pvtu frame: its pieces (Source relative to the .pvtu) read and concatenated in order;
    "pieces" is their number."""
    root = ET.parse(path).getroot()
    if root.get("type") != "PUnstructuredGrid":
        raise ValueError(f"{path}: VTKFile type {root.get('type')}, expected PUnstructuredGrid")
    sources = [p.get("Source") for p in root.find("PUnstructuredGrid").findall("Piece")]
    parts = [read(os.path.join(os.path.dirname(path), s)) for s in sources]
    names = [a.get("Name") for a in root.find("PUnstructuredGrid/PPointData")]
    out = {"n": sum(p["n"] for p in parts), "time": parts[0]["time"] if parts else None, "pieces": len(parts)}
    for key in ["points"] + names:
        out[key] = np.concatenate([p[key] for p in parts])
    return out


def read(path):
    """Returns a dict: n, points (n x 3), time, and every point-data array (n or n x k)."""
    if str(path).endswith(".pvtu"):
        return read_pvtu(path)
    raw = open(path, "rb").read()
    marker = raw.find(b"<AppendedData")
    blob = b""
    if marker >= 0:
        start = raw.index(b"_", marker) + 1  # the raw data begins after the underscore
        end = raw.rfind(b"</AppendedData>")
        blob = raw[start:end]
        root = ET.fromstring(raw[:marker] + b"</VTKFile>")
    else:
        root = ET.fromstring(raw)
    compressed = root.get("compressor") is not None
    piece = root.find("UnstructuredGrid/Piece")
    n = int(piece.get("NumberOfPoints"))

    def values(arr):
        dtype = _TYPES[arr.get("type")]
        if arr.get("format") == "appended":
            return _decode_appended(blob, int(arr.get("offset")), dtype, compressed)
        return _decode_inline(arr.text, dtype)

    out = {"n": n}
    tv = root.find("UnstructuredGrid/FieldData/DataArray[@Name='TimeValue']")
    if tv is None:  # frames of earlier versions kept it inside the Piece
        tv = piece.find("FieldData/DataArray[@Name='TimeValue']")
    out["time"] = float(tv.text) if tv is not None else None
    out["points"] = values(piece.find("Points/DataArray")).reshape(n, 3)
    for arr in piece.find("PointData"):
        k = int(arr.get("NumberOfComponents", "1"))
        v = values(arr)
        if len(v) != n * k:
            raise ValueError(f"{path}: {arr.get('Name')} has {len(v)} values, expected {n * k}")
        out[arr.get("Name")] = v.reshape(n, k) if k > 1 else v
    return out


def index(pvd_path):
    """[(time, frame path relative to the .pvd's folder)] from a .pvd collection."""
    root = ET.parse(pvd_path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]
