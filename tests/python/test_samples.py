"""calib_client's sample tables, CSV readers, batching and token check, without
a server. Run by ctest (python_samples_test) with build/python on sys.path.
"""
import math
import os
import re
import sys
import tempfile
import unittest

sys.path.insert(0, os.environ.get("CALIB_PYTHON_STUBS", "build/python"))

import calib_client as cc  # noqa: E402

MOCAP_CSV = """# a comment, then a blank line

timestamp_s,ff_tip.x,ff_tip.y,ff_tip.z,hand.ff.3.x,hand.ff.3.y,hand.ff.3.z
0.000000, 12.5,-40.25,310.0,,,\r
0.004167,12.6,-40.20,310.1,NaN,nan,nan
0.008333,12.7,-40.15,310.2,1.0,2.0,3.0
"""


class SamplesTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()

    def tearDown(self):
        self.tmp.cleanup()

    def write(self, name, text):
        path = os.path.join(self.tmp.name, name)
        with open(path, "w", newline="") as f:
            f.write(text)
        return path

    def test_mocap_csv_reads_ids_units_and_visibility(self):
        mocap = cc.read_mocap_csv(self.write("m.csv", MOCAP_CSV))
        self.assertEqual(mocap.marker_ids, ["ff_tip", "hand.ff.3"])  # id = before the last '.'
        self.assertEqual(mocap.timestamps_s, [0.0, 0.004167, 0.008333])
        self.assertEqual(mocap.visible, [True, False, True, False, True, True])
        self.assertEqual(mocap.positions_m[:6], [0.0125, -0.04025, 0.31, 0.0, 0.0, 0.0])
        self.assertEqual(mocap.positions_m[-3:], [0.001, 0.002, 0.003])
        metres = cc.read_mocap_csv(self.write("m.csv", MOCAP_CSV), unit="m")
        self.assertEqual(metres.positions_m[0], 12.5)

    def test_csv_errors_name_file_line_and_column(self):
        bad = self.write("bad.csv", "timestamp_s,a.x,a.y,a.z\n0,1,2,abc\n")
        with self.assertRaisesRegex(ValueError, r"bad.csv:2: column 'a.z': not a number: 'abc'"):
            cc.read_mocap_csv(bad)
        half = self.write("half.csv", "timestamp_s,a.x,a.y,a.z\n0,1,,3\n")
        with self.assertRaisesRegex(ValueError, "all numbers or all NaN"):
            cc.read_mocap_csv(half)
        short = self.write("short.csv", "timestamp_s,FFJ3\n0,1\n0.1\n")
        with self.assertRaisesRegex(ValueError, r"short.csv:3: 1 cells, the header has 2"):
            cc.read_sensors_csv(short)
        with self.assertRaisesRegex(ValueError, "unit: 'cm'"):
            cc.read_mocap_csv(bad, unit="cm")

    def test_shapes_and_timestamps_are_checked(self):
        with self.assertRaisesRegex(ValueError, r"positions_m: 5 values, must be frames x markers"):
            cc.MocapData(["a"], [0.0, 1.0], [0.0] * 5)
        with self.assertRaisesRegex(ValueError, r"timestamps_s\[1\] = 0.5"):
            cc.SensorData(["J"], [1.0, 0.5], [1, 2])
        with self.assertRaisesRegex(ValueError, r"raw: sample 1 joint 'J' is nan"):
            cc.SensorData(["J"], [0.0, 1.0], [1, math.nan])
        nested = cc.SensorData(["A", "B"], (0.0, 1.0), [[1, 2], [3, 4]])
        self.assertEqual(nested.raw, [1.0, 2.0, 3.0, 4.0])

    def test_batches_spread_both_streams_like_calibctl(self):
        frames, samples = 2500, 5000
        mocap = cc.MocapData(["a"], [i / 480 for i in range(frames)], [0.1] * frames * 3)
        sensors = cc.SensorData(["J"], [i / 1000 for i in range(samples)], [7.0] * samples)
        batcher = cc.Batcher(mocap, sensors, mocap_frames_per_batch=1000)
        self.assertEqual(batcher.batch_count, 3)  # ceil(2500 / 1000)
        batches = [batcher.batch(seq) for seq in range(3)]
        self.assertEqual([len(b.mocap.timestamps_s) for b in batches], [833, 833, 834])
        self.assertEqual([len(b.sensors.timestamps_s) for b in batches], [1666, 1667, 1667])
        self.assertEqual([b.seq for b in batches], [0, 1, 2])
        self.assertEqual(batcher.batch(1).SerializeToString(), batches[1].SerializeToString())
        with self.assertRaises(IndexError):
            batcher.batch(3)
        self.assertEqual(cc.Batcher(None, None).batch_count, 0)

    def test_token_check(self):
        self.assertEqual(cc.check_token(" abc123\n"), "abc123")
        for token, bad in (("tok\tx", "'\\t' at position 3"), ("a\nb", "'\\n' at position 1"),
                           ("tok é", "' ' at position 3"), ("", "empty")):
            with self.assertRaisesRegex(ValueError, re.escape(bad)):
                cc.check_token(token)

    def test_upload_options_validate(self):
        with self.assertRaisesRegex(ValueError, r"UploadOptions.window = 0: must be >= 1"):
            cc.UploadOptions(window=0).validate()


if __name__ == "__main__":
    unittest.main()
