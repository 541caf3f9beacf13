"""The whole flow through the INSTALLED calib_client, nothing else of the repo.

Run by test_package.py with a fresh venv's python (`python -I`, so neither
build/python nor PYTHONPATH is on sys.path). Environment: CALIB_SERVER,
CALIB_TOKEN_FILE (read by cc.connect, as by calibctl), CALIB_SIM (a
`calibctl simulate` directory: robot.json, truth.json, the CSV files),
CALIBCTL, CALIB_VENV.

robot.json -> robot; tracking session from NumPy arrays, interrupted after 3
acks and resumed; the same batches as calibctl's (a calibctl re-upload of the
CSV files is all duplicates); loop session from the CSV files; a cancelled
job raises CalibrationFailed; the calibration is waited on, its curves match
the simulator's truth, the manual loop error is beaten.
"""
import json
import os
import subprocess
import unittest

import grpc
import numpy as np
from google.protobuf import json_format

import calib_client as cc

SIM = os.environ.get("CALIB_SIM", "")


def sim_path(name):
    return os.path.join(SIM, name)


def numpy_session(stem):
    """A session's CSV files read with NumPy: what a lab script would hold."""
    with open(sim_path(stem + ".mocap.csv")) as f:
        header = f.readline().strip().split(",")
    ids = [c[:-2] for c in header[1::3]]
    mocap = np.genfromtxt(sim_path(stem + ".mocap.csv"), delimiter=",", skip_header=1)
    positions_m = mocap[:, 1:].reshape(len(mocap), len(ids), 3) / 1000.0  # NaN: not visible
    with open(sim_path(stem + ".sensors.csv")) as f:
        joints = f.readline().strip().split(",")[1:]
    sensors = np.loadtxt(sim_path(stem + ".sensors.csv"), delimiter=",", skiprows=1)
    return (cc.MocapData(ids, mocap[:, 0], positions_m),
            cc.SensorData(joints, sensors[:, 0], sensors[:, 1:]))


class Interrupted(Exception):
    pass


class PackageFlowTest(unittest.TestCase):
    def test_full_flow(self):
        self.assertTrue(cc.__file__.startswith(os.environ["CALIB_VENV"]), cc.__file__)
        with self.assertRaisesRegex(ValueError, r"character '\\t' at position 3"):
            cc.connect(token="tok\tx")
        with cc.connect(token="wrong") as bad:
            with self.assertRaises(grpc.RpcError) as denied:
                bad.ListRobots(cc.ListRobotsRequest())
            self.assertEqual(denied.exception.code(), grpc.StatusCode.UNAUTHENTICATED)

        client = cc.connect()  # CALIB_SERVER, CALIB_TOKEN_FILE
        self.addCleanup(client.close)
        with open(sim_path("robot.json")) as f:
            config = json_format.Parse(f.read(), cc.RobotConfig())
        robot = client.CreateRobot(cc.CreateRobotRequest(
            robot_id="py-hand", robot=cc.Robot(builtin_model="shadow_hand", config=config)))
        tracking = client.CreateSession(cc.CreateSessionRequest(
            parent=robot.name, session_id="tracking",
            session=cc.Session(kind=cc.Session.TRACKING)))
        loop = client.CreateSession(cc.CreateSessionRequest(
            parent=robot.name, session_id="loop-th-ff",
            session=cc.Session(kind=cc.Session.LOOP_CLOSURE, loop_fingertips=["th", "ff"])))

        # Tracking from NumPy arrays; interrupted (on_progress raising, as a
        # Ctrl-C would) after 3 acks, then resumed.
        mocap, sensors = numpy_session("tracking")
        batches = cc.Batcher(mocap, sensors).batch_count
        self.assertGreater(batches, 4)

        def stop_after_3(progress):
            if progress.acked_batches == 3:
                raise Interrupted()

        with self.assertRaises(Interrupted):
            client.upload(tracking.name, mocap, sensors, on_progress=stop_after_3)
        status = client.GetUploadStatus(cc.GetUploadStatusRequest(session=tracking.name))
        self.assertGreaterEqual(status.next_seq, 3)
        self.assertLess(status.next_seq, batches)
        resumed = client.upload(tracking.name, mocap, sensors,
                                options=cc.UploadOptions(resume=True))
        # Batches the server had in hand when the stream was cancelled may be
        # committed after the status call: the resume starts one before what
        # it finds then, and those come back as duplicates too.
        self.assertGreaterEqual(resumed.first_seq, status.next_seq - 1)
        self.assertGreaterEqual(resumed.duplicates, 1)  # the overlap, checked by the server
        self.assertEqual(resumed.acked_batches, batches - resumed.first_seq)
        self.assertEqual(resumed.session_mocap_frames, mocap.frames)
        self.assertEqual(resumed.session_sensor_samples, sensors.samples)
        self.assertGreater(resumed.committed_mocap_frames, 0)
        self.assertLessEqual(resumed.committed_mocap_frames, mocap.frames - status.mocap_frames)

        # calibctl re-sending the CSV files: every batch a duplicate, so the
        # NumPy path built calibctl's batches byte for byte.
        again = subprocess.run(
            [os.environ["CALIBCTL"], "--json", "upload", "py-hand/tracking", "--mocap",
             sim_path("tracking.mocap.csv"), "--sensors", sim_path("tracking.sensors.csv"),
             "--seal"], capture_output=True, text=True)
        self.assertEqual(again.returncode, 0, again.stderr)
        self.assertEqual(json.loads(again.stdout)["duplicates"], batches)

        # Loop session from the CSV files, sealed.
        uploaded = client.upload_csv(loop.name, sim_path("loop-th-ff.mocap.csv"),
                                     sim_path("loop-th-ff.sensors.csv"), seal=True)
        self.assertEqual(uploaded.duplicates, 0)
        self.assertEqual(uploaded.session_mocap_frames, 4800)
        sessions = [tracking.name, loop.name]

        # A cancelled job: wait_for_calibration raises with its last state.
        doomed = client.CreateCalibration(cc.CreateCalibrationRequest(
            parent=robot.name, calibration_id="doomed",
            calibration=cc.Calibration(sessions=sessions)))
        client.CancelCalibration(cc.CancelCalibrationRequest(name=doomed.name))
        with self.assertRaises(cc.CalibrationFailed) as failed:
            client.wait_for_calibration(doomed, timeout_s=120)
        self.assertEqual(failed.exception.calibration.state, cc.Calibration.CANCELLED)

        job = client.CreateCalibration(cc.CreateCalibrationRequest(
            parent=robot.name, calibration_id="py",
            calibration=cc.Calibration(sessions=sessions)))
        stages = []
        done = client.wait_for_calibration(
            job, timeout_s=600, on_update=lambda c: stages.append(c.current_stage))
        self.assertEqual(done.state, cc.Calibration.SUCCEEDED)
        self.assertEqual(stages[-1], cc.STAGE_DONE)
        self.assertEqual(stages, sorted(stages))

        result = client.GetCalibrationResult(cc.GetCalibrationResultRequest(name=job.name))
        with open(sim_path("truth.json")) as f:
            truth = json.load(f)
        worst = 0.0
        for sensor in truth["sensors"]:
            joint = next(j for j in result.joints if j.joint == sensor["joint"])
            self.assertEqual(joint.joint_status, cc.JOINT_OK, joint.message)
            table = np.array(sorted(sensor["true_curve_raw_deg"]))
            raw = np.array([p.raw for p in joint.curve_points])
            error = np.array([p.angle_deg for p in joint.curve_points]) - np.interp(
                raw, table[:, 0], table[:, 1])
            if not joint.joint.startswith("WR"):
                worst = max(worst, float(np.sqrt(np.mean(error ** 2))))
        print(f"worst finger-joint curve RMS vs truth: {worst:.3f} deg")
        self.assertLess(worst, 0.6)  # test_calibration.py's bound for this 30 s session

        new = client.ValidateCalibration(cc.ValidateCalibrationRequest(
            calibration=job.name, session=loop.name))
        self.assertLess(new.calibrated.mean_m, new.manual.mean_m)


if __name__ == "__main__":
    unittest.main()
