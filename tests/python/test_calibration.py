"""The whole calibration flow from Python, through the generated stubs.

A robot simulated and uploaded by calibctl (the simulator knows the truth),
then, all from Python: create a calibration, watch it to the end, read the
result, compare it with the truth, validate it on a loop session, export it.
Run by ctest (python_calibration_test), which sets CALIBD, CALIBCTL,
CALIB_MODELS_DIR and CALIB_PYTHON_STUBS.
"""
import bisect
import json
import math
import os
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.environ.get("CALIB_PYTHON_STUBS", "build/python"))
sys.path.insert(0, os.path.dirname(__file__))

from calib_client.calib.v1 import calib_service_pb2 as api  # noqa: E402
from calib_client.calib.v1 import calib_service_pb2_grpc as api_grpc  # noqa: E402
from calib_client.calib.v1 import calibration_pb2  # noqa: E402
from test_data_plane import Calibd  # noqa: E402


def true_angle_deg(table, raw):
    """The true curve (truth.json's dense raw/deg table) at `raw`."""
    table = sorted(table)
    raws = [p[0] for p in table]
    i = bisect.bisect_left(raws, raw)
    if i == 0:
        return table[0][1]
    if i == len(table):
        return table[-1][1]
    (r0, a0), (r1, a1) = table[i - 1], table[i]
    return a0 + (a1 - a0) * (raw - r0) / (r1 - r0)


class CalibrationFlowTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.calibd = Calibd(self.tmp.name)
        self.stub = api_grpc.CalibServiceStub(self.calibd.channel)
        port = self.calibd.port
        self.sim = os.path.join(self.tmp.name, "sim")
        subprocess.run(
            [os.environ["CALIBCTL"], "--server", "127.0.0.1:" + port, "--token",
             self.calibd.token, "simulate", "--out", self.sim, "--seed", "5", "--duration-s",
             "30", "--loop-duration-s", "10", "--loops", "th-ff", "--upload", "py-hand"],
            check=True, stdout=subprocess.DEVNULL)

    def tearDown(self):
        self.calibd.stop()
        self.tmp.cleanup()

    def test_full_flow(self):
        md = self.calibd.metadata()
        request = api.CreateCalibrationRequest(parent="robots/py-hand", calibration_id="py")
        request.calibration.sessions.extend(
            ["robots/py-hand/sessions/tracking", "robots/py-hand/sessions/loop-th-ff"])
        created = self.stub.CreateCalibration(request, metadata=md)
        self.assertEqual(created.state, calibration_pb2.Calibration.QUEUED)

        # Watch: stages arrive in order, the last message is terminal.
        stages = []
        last = None
        for c in self.stub.WatchCalibration(
                api.WatchCalibrationRequest(name=created.name), metadata=md, timeout=300):
            if not stages or stages[-1] != c.current_stage:
                stages.append(c.current_stage)
            last = c
        self.assertEqual(last.state, calibration_pb2.Calibration.SUCCEEDED, last.error_message)
        self.assertIn(calibration_pb2.STAGE_ALIGNMENT, stages)
        self.assertEqual(stages[-1], calibration_pb2.STAGE_DONE)
        self.assertEqual(stages, sorted(stages))  # in the order the job runs them

        result = self.stub.GetCalibrationResult(
            api.GetCalibrationResultRequest(name=created.name, include_angles=True), metadata=md)
        with open(os.path.join(self.sim, "truth.json")) as f:
            truth = json.load(f)
        worst = 0.0
        for sensor in truth["sensors"]:
            joint = next(j for j in result.joints if j.joint == sensor["joint"])
            self.assertEqual(joint.joint_status, calibration_pb2.JOINT_OK, joint.message)
            errors = [p.angle_deg - true_angle_deg(sensor["true_curve_raw_deg"], p.raw)
                      for p in joint.curve_points]
            rms = math.sqrt(sum(e * e for e in errors) / len(errors))
            if not joint.joint.startswith("WR"):
                worst = max(worst, rms)
        self.assertLess(worst, 0.6)  # a 30 s session; the engine's tests bound 60 s at 0.5
        self.assertEqual(len(result.angles), 1)
        self.assertEqual(len(result.angles[0].angles_deg),
                         len(result.angles[0].timestamps_s) * len(result.angles[0].joints))

        # Validation on the loop session: the new calibration closes the loop
        # better than the manual one.
        new = self.stub.ValidateCalibration(api.ValidateCalibrationRequest(
            calibration=created.name, session="robots/py-hand/sessions/loop-th-ff"), metadata=md)
        manual = self.stub.ValidateCalibration(api.ValidateCalibrationRequest(
            calibration="robots/py-hand/calibrations/manual",
            session="robots/py-hand/sessions/loop-th-ff"), metadata=md)
        self.assertLess(new.calibrated.mean_m, manual.calibrated.mean_m)
        # The contact error over time, manual vs new on one time axis, and
        # the same figures as the series summarises.
        self.assertGreater(len(new.time_s), 10)
        self.assertLessEqual(len(new.time_s), 400)
        self.assertEqual(len(new.calibrated_error_m), len(new.time_s))
        self.assertEqual(len(new.manual_error_m), len(new.time_s))
        self.assertEqual(list(new.time_s), sorted(new.time_s))
        self.assertLessEqual(max(new.calibrated_error_m), new.calibrated.max_m + 1e-9)
        self.assertLess(sum(new.calibrated_error_m), sum(new.manual_error_m))

        exported = self.stub.ExportCalibration(api.ExportCalibrationRequest(
            name=created.name, format=api.ExportCalibrationRequest.JSON), metadata=md)
        document = json.loads(exported.content)
        self.assertEqual(document["schema"], "calib.calibration/1")
        yaml_export = self.stub.ExportCalibration(api.ExportCalibrationRequest(
            name=created.name, format=api.ExportCalibrationRequest.SHADOW_YAML), metadata=md)
        self.assertLessEqual(yaml_export.max_interpolation_error_deg, 0.05)


if __name__ == "__main__":
    unittest.main()
