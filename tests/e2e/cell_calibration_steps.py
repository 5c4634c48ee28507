"""The calibration chain of a simulated cell, scored against the simulator's ground truth: the same steps and
the same bounds for every way the cell is simulated (scancell-sim over loopback sockets,
test_daemon_calibrates_simulated_cell.py; the devices inside the daemon, test_daemon_runs_in_process_cell.py),
so the two give comparable accuracy figures (issue 17).

A test class mixes in CalibrationSteps and sets `client`, `truth` (the simulator's ground_truth.json) and
`work` (a folder for fetched clouds). The steps run in order, each needing the ones before: scanner, TCP,
time offset and turntable calibration, validation, a scan of the mould at three table angles and its
reprocess after a recalibration, each printed and scored against truth.
"""
import json
import math
import os
import struct
import time


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def apply(r, v):
    return [sum(r[i][k] * v[k] for k in range(3)) for i in range(3)]


def inverse(rotation, translation):
    rt = transpose(rotation)
    return rt, [-x for x in apply(rt, translation)]


def compose(a, b):
    (ra, ta), (rb, tb) = a, b
    return matmul(ra, rb), [x + y for x, y in zip(apply(ra, tb), ta)]


def from_pose(pose):
    w, x, y, z = pose["qw"], pose["qx"], pose["qy"], pose["qz"]
    rotation = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    return rotation, [pose["x"], pose["y"], pose["z"]]


def from_matrix(value):
    return value["rotation"], value["translation_mm"]


def angle_deg(ra, rb):
    r = matmul(transpose(ra), rb)
    return math.degrees(math.acos(max(-1.0, min(1.0, (r[0][0] + r[1][1] + r[2][2] - 1) / 2))))


class CalibrationSteps:
    done = set()  # the steps that succeeded; each later step needs the ones before it (set per class)

    def run_job(self, job, timeout_s):
        started = time.monotonic()
        job_id = self.client.submit(job)
        record = self.client.wait(job_id, timeout_s)
        print(f"{job['kind']}: {record['state']} in {time.monotonic() - started:.1f} s")
        self.assertEqual(record["state"], "succeeded", record.get("error"))
        return record["result"]

    def require(self, step):
        if step not in type(self).done:
            self.skipTest(f"needs the {step} step, which did not succeed")

    def test_1_scanner_calibration(self):
        truth = self.truth
        scanner = self.run_job({"kind": "calibrate_scanner", "activate": True}, 300)
        print("calibrate_scanner:", json.dumps(scanner))
        self.assertLess(abs(scanner["fx_px"] / truth["camera"]["fx_px"] - 1), 1e-3)
        self.assertLess(abs(scanner["fy_px"] / truth["camera"]["fy_px"] - 1), 1e-3)
        self.assertLess(scanner["d_n_mm"], 0.015)
        type(self).done.add("scanner")

    def test_2_tcp_calibration(self):
        self.require("scanner")
        truth = self.truth
        tcp = self.run_job({"kind": "calibrate_tcp", "activate": True}, 600)
        print("calibrate_tcp:", json.dumps({k: v for k, v in tcp.items() if k != "skipped_poses"}))
        # The calibrated scanner frame is the hole block's frame at stage position 0, seen from the flange
        # pose the scanner calibration was taken at: so the true value of what calibrate_tcp estimates is
        # flange_from_block = flange_from_base(taught pose, as read) · base_from_block (the simulator's).
        calibration = self.client.call("calibration.get", {"id": tcp["scanner_calibration_id"]})["data"]
        block = next(o for o in truth["objects"] if o["kind"] == "hole_block")
        base_from_block = compose(from_matrix(truth["stage"]["base_from_stage_at_motor_zero"]),
                                  from_matrix(block["parent_from_object"]))
        ideal = compose(inverse(*from_pose(calibration["taken_at"]["base_from_flange"])), base_from_block)
        estimated = from_pose(tcp["flange_from_scanner"])
        translation_error_mm = math.dist(estimated[1], ideal[1])
        rotation_error_deg = angle_deg(estimated[0], ideal[0])
        # Where a point of the measuring field lands (the field lies ~20 mm around the camera's optical axis
        # in the block frame, at the stage travel's middle).
        field_error_mm = 0.0
        for x in (0.0, 16.0, 32.0):
            for y in (0.0, 16.0, 32.0):
                for z in (0.0, 10.0, 20.0):
                    a = [u + v for u, v in zip(apply(estimated[0], [x, y, z]), estimated[1])]
                    b = [u + v for u, v in zip(apply(ideal[0], [x, y, z]), ideal[1])]
                    field_error_mm = max(field_error_mm, math.dist(a, b))
        sphere = next(o for o in truth["objects"] if o["name"] == "fixed_sphere")["centre_in_frame_mm"]
        sphere_error_mm = math.dist(tcp["sphere_center_base_mm"], sphere)
        print(f"TCP against truth: translation {translation_error_mm:.4f} mm, rotation {rotation_error_deg:.4f}°, "
              f"worst field point {field_error_mm:.4f} mm, sphere centre {sphere_error_mm:.4f} mm, {tcp['poses']} poses")
        self.assertLess(sphere_error_mm, 0.1)
        self.assertLess(translation_error_mm, 0.1)
        self.assertLess(rotation_error_deg, 0.05)
        type(self).done.add("tcp")

    def test_3_time_offset_calibration(self):
        self.require("tcp")
        offset = self.run_job({"kind": "calibrate_time_offset", "activate": True, "pairs": 3}, 300)
        print("calibrate_time_offset:", json.dumps({k: v for k, v in offset.items() if k != "passes"}))
        # The simulator's stamps are exact; what is left is its render and transfer latency, a few ms.
        self.assertLess(abs(offset["camera_to_robot_time_offset_s"]), 0.05)
        type(self).done.add("time_offset")

    def test_4_turntable_calibration(self):
        self.require("tcp")
        table = self.run_job({"kind": "calibrate_turntable", "activate": True}, 900)
        print("calibrate_turntable:", json.dumps(table))
        true_direction = self.truth["turntable"]["axis_direction"]
        true_point = self.truth["turntable"]["axis_point_mm"]
        direction = table["axis_direction_base"]
        cosine = sum(a * b for a, b in zip(direction, true_direction))
        direction_error_deg = math.degrees(math.acos(max(-1.0, min(1.0, cosine))))
        # The axis position: the true axis point's distance from the estimated axis line.
        offset = [a - b for a, b in zip(true_point, table["axis_point_base_mm"])]
        along = sum(a * b for a, b in zip(offset, direction))
        position_error_mm = math.sqrt(max(0.0, sum(a * a for a in offset) - along * along))
        print(f"turntable against truth: axis direction {direction_error_deg:.4f}°, position {position_error_mm:.4f} mm")
        self.assertLess(direction_error_deg, 0.02)
        self.assertLess(position_error_mm, 0.1)
        type(self).done.add("turntable")

    def test_5_validation(self):
        self.require("turntable")
        validation = self.run_job({"kind": "validate"}, 600)
        print("validate:", json.dumps(validation))
        self.assertLess(validation["merged_sphere"]["d_system_mm"], 0.05)
        type(self).done.add("validate")

    def test_6_scan_the_mould(self):
        self.require("turntable")
        # A patch of the mould (table frame; the mould's own frame is table + (0, −150, 120)), its height
        # range within two layers of the depth of field, from three table angles.
        box = {"min_table_mm": [-250.0, -300.0, 100.0], "max_table_mm": [100.0, 0.0, 137.0]}
        work = self.work
        scan_job_id = self.client.submit({"kind": "scan", "mode": "continuous", "frame": "base", "box": box,
                                          "table_angles_deg": [0, 120, 240], "speed_mm_s": 40,
                                          "profile_spacing_mm": 2.0})
        record = self.client.wait(scan_job_id, 900)
        self.assertEqual(record["state"], "succeeded", record.get("error"))
        scan = record["result"]
        print("scan:", json.dumps({k: v for k, v in scan.items() if k not in ("plan_notes", "footprint")}))
        # The pipeline keeps up. The camera's GigE stream over loopback loses a few frames to the CPU the
        # renderer takes on two cores; those are reported, and bounded here.
        self.assertEqual(scan["frames_dropped_by_pipeline"], 0)
        self.assertLess(scan["frames_lost_by_camera"], 0.05 * (scan["frames"] + scan["frames_lost_by_camera"]))
        path = os.path.join(work, "mould.ply")
        fetched = self.client.fetch_cloud(scan["cloud_id"], path)
        self.assertTrue(fetched["verified_whole_file"])
        points = read_binary_ply(path)
        self.assertEqual(len(points), scan["points"])

        rms_mm, counted, coverage = self.score_against_the_mould(points, box, scan["footprint"], "mould")
        self.assertGreater(counted, 10000)
        self.assertLess(rms_mm, 0.1)
        self.assertGreater(coverage, 0.95)
        type(self).mould_scan = {"job_id": scan_job_id, "result": scan, "box": box}
        type(self).done.add("scan")

    def test_6b_reprocess_after_recalibrating(self):
        """Issue 17: the recorded mould scan through a new time-offset calibration (reprocess, no hardware):
        the new cloud is scored against the true surface as the live one was."""
        self.require("scan")
        recalibrated = self.run_job({"kind": "calibrate_time_offset", "activate": True, "pairs": 2}, 300)
        scan = type(self).mould_scan
        job_id = self.client.submit({"kind": "reprocess", "scan_job_id": scan["job_id"]})
        record = self.client.wait(job_id, 600)
        self.assertEqual(record["state"], "succeeded", record.get("error"))
        result = record["result"]
        print("reprocess:", json.dumps({k: v for k, v in result.items() if k != "pictures"}))
        self.assertEqual(record["calibrations"]["time_offset"], recalibrated["calibration_id"], record)
        self.assertEqual(result["source_job_id"], scan["job_id"])
        # The same profiles through nearly the same calibrations: nearly every point again.
        self.assertGreater(result["points"], 0.98 * scan["result"]["points"])
        path = os.path.join(self.work, "mould-reprocessed.ply")
        self.assertTrue(self.client.fetch_cloud(result["cloud_id"], path)["verified_whole_file"])
        points = read_binary_ply(path)
        self.assertEqual(len(points), result["points"])
        rms_mm, counted, coverage = self.score_against_the_mould(points, scan["box"], scan["result"]["footprint"],
                                                                 "reprocessed mould")
        self.assertGreater(counted, 10000)
        self.assertLess(rms_mm, 0.1)
        self.assertGreater(coverage, 0.95)

    def score_against_the_mould(self, points, box, footprint, what):
        """RMS distance of a cloud (base at θ = 0) to the mould's true surface, the points counted, and the
        coverage of the cells of the box the plan's footprint sees."""
        mould = next(o for o in self.truth["objects"] if o["name"] == "mould")
        surface = mould["surface"]
        # The true surface in base at θ = 0 (the cloud's frame): base_from_table · table_from_mould.
        base_from_mould = compose(from_matrix(self.truth["turntable"]["base_from_table_at_motor_zero"]),
                                  from_matrix(mould["parent_from_object"]))
        mould_from_base = inverse(*base_from_mould)
        offset = mould["parent_from_object"]["translation_mm"]
        # The patch in the mould's frame, on a 3 mm grid, for coverage.
        lo = [box["min_table_mm"][i] - offset[i] for i in (0, 1)]
        hi = [box["max_table_mm"][i] - offset[i] for i in (0, 1)]
        lo = [max(lo[0], -surface["half_x_mm"]), max(lo[1], -surface["half_y_mm"])]
        hi = [min(hi[0], surface["half_x_mm"]), min(hi[1], surface["half_y_mm"])]
        cell_mm = 3.0
        columns, rows = int((hi[0] - lo[0]) // cell_mm), int((hi[1] - lo[1]) // cell_mm)
        # The cells the plan can see: under some pass's field (its footprint, in the table frame at θ = 0).
        visible = set()
        for column in range(columns):
            for row in range(rows):
                x = lo[0] + (column + 0.5) * cell_mm + offset[0]
                y = lo[1] + (row + 0.5) * cell_mm + offset[1]
                for foot in footprint:
                    (ax, ay, _), (bx, by, _) = foot["from_table_mm"], foot["to_table_mm"]
                    dx, dy = bx - ax, by - ay
                    t = max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)))
                    if math.hypot(x - ax - t * dx, y - ay - t * dy) < 0.5 * foot["width_mm"] - 2.0:
                        visible.add((column, row))
                        break
        seen = set()
        squares, counted, outliers = 0.0, 0, 0
        for k, p in enumerate(points):
            q = [u + v for u, v in zip(apply(mould_from_base[0], p), mould_from_base[1])]
            if abs(q[0]) > surface["half_x_mm"] or abs(q[1]) > surface["half_y_mm"]:
                continue
            column, row = int((q[0] - lo[0]) // cell_mm), int((q[1] - lo[1]) // cell_mm)
            if 0 <= column < columns and 0 <= row < rows:
                seen.add((column, row))
            if k % 5 == 0:  # every fifth point for the distance: plenty for an RMS
                distance = q[2] - freeform_height(surface, q[0], q[1])
                squares += distance * distance
                counted += 1
                outliers += abs(distance) > 0.5
        rms_mm = math.sqrt(squares / max(1, counted))
        coverage = len(seen & visible) / float(max(1, len(visible)))
        print(f"{what} against truth: RMS {rms_mm:.4f} mm over {counted} points ({outliers} beyond 0.5 mm), "
              f"coverage {100 * coverage:.1f} % of the {len(visible)} cells ({cell_mm:g} mm) the plan sees, "
              f"which are {100 * len(visible) / (columns * rows):.1f} % of the patch; "
              f"{len(seen)} cells have points")
        return rms_mm, counted, coverage

def read_binary_ply(path, partial=False):
    """The points of a binary little-endian PLY of float x, y, z (the daemon's clouds). A partial cloud (a
    killed scan) may hold a few bytes beyond the count in its header, which a reader ignores."""
    with open(path, "rb") as file:
        header = b""
        while not header.endswith(b"end_header\n"):
            line = file.readline()
            if not line:
                raise AssertionError("PLY header without end_header")
            header += line
        text = header.decode("ascii")
        assert text.startswith("ply\nformat binary_little_endian 1.0\n"), text[:60]
        count = int(next(l for l in text.splitlines() if l.startswith("element vertex")).split()[2])
        data = file.read()
    if partial:
        assert len(data) >= 12 * count, f"{len(data)} bytes for {count} vertices"
        data = data[:12 * count]
    assert len(data) == 12 * count, f"{len(data)} bytes for {count} vertices"
    return list(struct.iter_unpack("<3f", data))


def freeform_height(surface, x, y):
    """The mould's height over its frame's x–y (the formula of its ground truth)."""
    z = 0.0
    for bump in surface["bumps"]:
        dx, dy = x - bump["x_mm"], y - bump["y_mm"]
        z += bump["amplitude_mm"] * math.exp(-(dx * dx + dy * dy) / (2 * bump["sigma_mm"] ** 2))
    z += (surface["wave_amplitude_mm"] * math.sin(2 * math.pi * x / surface["wave_length_mm"] + surface["wave_phase_rad"])
          * math.cos(math.pi * y / (2 * surface["half_y_mm"])))
    return z


