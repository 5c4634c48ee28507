#!/usr/bin/env python3
"""The example scripts (examples/calibrate_cell.sh, examples/scan_object.sh) against the simulated cell:
they must succeed, and what they fetch must be what a user expects: every picture a valid PNG of plausible,
non-blank content, the cloud a valid binary PLY that Open3D opens (when python3-open3d is installed).

usage: test_example_scripts.py BUILD_DIR SOURCE_DIR [--scanner-and-tcp-only]
The whole cell by default (scanner, TCP, turntable, then a scan of the mould); with the flag only the
scanner and TCP calibrations (a quick run by hand: the turntable calibration takes minutes).
"""
import os
import struct
import subprocess
import sys
import unittest
import zlib

BUILD, SOURCE = sys.argv[1], sys.argv[2]
WITH_SCAN = "--scanner-and-tcp-only" not in sys.argv
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from simulated_cell import SimulatedCell  # noqa: E402


def png_summary(path):
    """(width, height, distinct byte values of the decompressed image data, rows that differ from the
    first) of a PNG, read with the standard library only; raises AssertionError for a broken file."""
    with open(path, "rb") as file:
        data = file.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise AssertionError(f"{path}: no PNG signature")
    position, chunks, idat = 8, [], b""
    while position < len(data):
        length, kind = struct.unpack(">I4s", data[position:position + 8])
        body = data[position + 8:position + 8 + length]
        (crc,) = struct.unpack(">I", data[position + 8 + length:position + 12 + length])
        if zlib.crc32(kind + body) & 0xffffffff != crc:
            raise AssertionError(f"{path}: chunk {kind} has a bad CRC")
        chunks.append(kind)
        if kind == b"IHDR":
            width, height, depth, colour = struct.unpack(">IIBB", body[:10])
        elif kind == b"IDAT":
            idat += body
        position += 12 + length
    if chunks[0] != b"IHDR" or chunks[-1] != b"IEND":
        raise AssertionError(f"{path}: chunks {chunks[:3]}…{chunks[-1:]}")
    pixels = zlib.decompress(idat)
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[colour]
    stride = 1 + width * channels * depth // 8
    if len(pixels) != height * stride:
        raise AssertionError(f"{path}: {len(pixels)} bytes of image data for {width}x{height}")
    rows = {pixels[r * stride + 1:(r + 1) * stride] for r in range(0, height, 7)}
    return width, height, len(set(pixels)), len(rows)


class ExampleScripts(unittest.TestCase):
    maxDiff = None

    def run_script(self, cell, *arguments, timeout_s=1800):
        result = subprocess.run([os.path.join(SOURCE, "examples", arguments[0])] + list(arguments[1:]),
                                env=cell.environment(), capture_output=True, text=True, timeout=timeout_s)
        print(result.stderr[-3000:], file=sys.stderr)
        self.assertEqual(result.returncode, 0, f"{arguments[0]} failed:\n{result.stderr[-3000:]}")
        return result.stdout

    def check_picture(self, path, width=None, height=None):
        self.assertTrue(os.path.exists(path), f"{path} was not fetched")
        w, h, byte_values, distinct_rows = png_summary(path)
        if width:
            self.assertEqual((w, h), (width, height), path)
        # Not blank: many byte values and rows that differ (a flat picture has a handful of each).
        self.assertGreater(byte_values, 30, path)
        self.assertGreater(distinct_rows, 20, path)
        print(f"{os.path.basename(path)}: {w}x{h}, {os.path.getsize(path)} bytes, {byte_values} byte values, "
              f"{distinct_rows} distinct sampled rows")

    def test_calibrate_then_scan(self):
        with SimulatedCell(BUILD, SOURCE) as cell:
            output = os.path.join(cell.work, "out")
            arguments = ["calibrate_cell.sh", output] + ([] if WITH_SCAN else ["--skip-turntable"])
            listing = self.run_script(cell, *arguments)
            kinds = ("scanner", "tcp", "time_offset", "turntable") if WITH_SCAN else ("scanner", "tcp", "time_offset")
            for kind in kinds:
                self.assertRegex(listing, rf"\d+: {kind} v1 \(active\)")
            # The jobs run in that order (1 scanner, 2 TCP, 3 time offset, 4 turntable). The scanner, TCP
            # and turntable jobs each write a report (1280x960) and a stripe overlay; the time offset none.
            pictured = [1, 2, 4] if WITH_SCAN else [1, 2]
            for job in pictured:
                self.check_picture(os.path.join(output, f"job-{job}-report.png"), 1280, 960)
                self.check_picture(os.path.join(output, f"job-{job}-stripe.png"))
            with cell.client() as client:
                for job in pictured:
                    names = [p["name"] for p in client.pictures(job) if "path" in p]
                    self.assertEqual(names, ["report", "stripe"], client.pictures(job))
            if not WITH_SCAN:
                return
            cloud = self.run_script(cell, "scan_object.sh", output).strip().splitlines()[-1]
            self.assertTrue(cloud.endswith(".ply"), cloud)
            self.check_picture(cloud.replace("scan-job-", "job-").replace(".ply", "-preview.png"), 1380, 560)
            self.check_picture(cloud.replace("scan-job-", "job-").replace(".ply", "-stripe.png"))
            checker = os.path.join(SOURCE, "tests", "clouds", "check_ply.py")
            subprocess.run(["/usr/bin/python3", checker, cloud], check=True)
            opened = subprocess.run(["/usr/bin/python3", checker, "--open3d", cloud])
            if opened.returncode == 77:
                print("Open3D is not installed: the cloud was checked as binary PLY only", file=sys.stderr)
            else:
                self.assertEqual(opened.returncode, 0)


if __name__ == "__main__":
    del sys.argv[1:3]
    if not WITH_SCAN:
        sys.argv.remove("--scanner-and-tcp-only")
    unittest.main(verbosity=2)
