#!/usr/bin/env python3
"""Checks point-cloud files the way a user's tools will read them.

usage: check_ply.py [--open3d] FILE.ply [EXPECTED_POINTS]

Always: the header is valid binary PLY (magic, `format binary_little_endian 1.0`, one `element vertex N`
with x, y, z properties of a PLY type, `end_header`) and the file holds exactly N vertices after it.
With --open3d: Open3D (Debian's python3-open3d, with /usr/bin/python3) opens it and finds the same N points,
all finite; exits 77 (skipped) when open3d is not importable.
Prints one line with what it found; exits 1 on the first problem.
"""
import math
import os
import sys

TYPE_BYTES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def fail(message):
    print(f"check_ply: {message}")
    sys.exit(1)


def check_header(path):
    with open(path, "rb") as file:
        data = file.read()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        fail(f"{path}: not a PLY file (no 'ply' magic line or no 'end_header')")
    lines = data[:end].decode("ascii", errors="replace").split("\n")
    if "format binary_little_endian 1.0" not in lines:
        fail(f"{path}: not binary little-endian PLY: {lines[1] if len(lines) > 1 else ''}")
    elements = [line.split() for line in lines if line.startswith("element ")]
    if not elements or elements[0][1] != "vertex":
        fail(f"{path}: the first element is not 'vertex'")
    count = int(elements[0][2])
    properties, stride = [], 0
    in_vertex = False
    for line in lines:
        words = line.split()
        if words[:1] == ["element"]:
            in_vertex = words[1] == "vertex"
        elif words[:1] == ["property"] and in_vertex:
            if words[1] == "list" or words[1] not in TYPE_BYTES:
                fail(f"{path}: unsupported vertex property {line!r}")
            properties.append(words[2])
            stride += TYPE_BYTES[words[1]]
    if properties[:3] != ["x", "y", "z"]:
        fail(f"{path}: the vertex properties start {properties[:3]}, not x, y, z")
    body = len(data) - (end + len("end_header\n"))
    if len(elements) == 1 and body != count * stride:
        fail(f"{path}: {body} bytes after the header, {count} vertices of {stride} bytes need {count * stride}")
    return count


def main(argv):
    use_open3d = "--open3d" in argv
    argv = [a for a in argv if a != "--open3d"]
    if not argv:
        print(__doc__)
        return 2
    path = argv[0]
    count = check_header(path)
    if len(argv) > 1 and count != int(argv[1]):
        fail(f"{path}: {count} vertices, expected {argv[1]}")
    if not use_open3d:
        print(f"{path}: binary PLY, {count} vertices, {os.path.getsize(path)} bytes")
        return 0
    try:
        import numpy
        import open3d
    except ImportError as error:
        print(f"skipped: open3d is not importable with {sys.executable} ({error})")
        return 77
    cloud = open3d.io.read_point_cloud(path, format="ply")
    points = numpy.asarray(cloud.points)
    if len(points) != count:
        fail(f"{path}: Open3D {open3d.__version__} read {len(points)} points, the header says {count}")
    if count and not numpy.isfinite(points).all():
        fail(f"{path}: Open3D read non-finite coordinates")
    extent = [float(x) for x in (points.max(axis=0) - points.min(axis=0))] if count else [0, 0, 0]
    print(f"{path}: Open3D {open3d.__version__} opened {len(points)} points, extent "
          f"{', '.join(f'{e:.2f}' for e in extent)} mm")
    return 0 if all(math.isfinite(e) for e in extent) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
