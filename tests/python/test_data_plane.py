"""The data plane from Python, through the generated stubs, against a real calibd.

Run by ctest (python_data_plane_test), which sets CALIBD, CALIB_MODELS_DIR and
CALIB_PYTHON_STUBS (build/python, where the build assembles calib_client).
"""
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.environ.get("CALIB_PYTHON_STUBS", "build/python"))

import grpc  # noqa: E402
from calib_client.calib.v1 import calib_service_pb2 as api  # noqa: E402
from calib_client.calib.v1 import calib_service_pb2_grpc as api_grpc  # noqa: E402
from calib_client.calib.v1 import robot_pb2, session_pb2  # noqa: E402
from calib_client.grpc_health.v1 import health_pb2, health_pb2_grpc  # noqa: E402


class Calibd:
    """A calibd process on a free loopback port with a fresh database."""

    def __init__(self, directory):
        self.db = os.path.join(directory, "calib.db")
        read_fd, write_fd = os.pipe()
        args = [os.environ["CALIBD"], "--db", self.db, "--listen", "127.0.0.1:0",
                "--ready-fd", str(write_fd)]
        if "CALIB_MODELS_DIR" in os.environ:
            args += ["--models-dir", os.environ["CALIB_MODELS_DIR"]]
        self.log = open(os.path.join(directory, "calibd.log"), "w")
        self.process = subprocess.Popen(args, pass_fds=(write_fd,), stderr=self.log)
        os.close(write_fd)
        with os.fdopen(read_fd) as ready:  # calibd writes its port once serving
            port = ready.read().strip()
        if not port:
            raise RuntimeError("calibd did not start; see " + self.log.name)
        self.port = port
        with open(self.db + ".admin-token") as f:
            self.token = f.read().strip()
        self.channel = grpc.insecure_channel("127.0.0.1:" + port)

    def metadata(self):
        return (("authorization", "Bearer " + self.token),)

    def stop(self):
        self.channel.close()
        self.process.terminate()
        self.process.wait(timeout=30)
        self.log.close()


def make_batch(config, seq, frames=200, samples=400, seed=3):
    """A synthetic batch in the column layout, with a fixed seed."""
    rng = random.Random(seed * 7919 + seq)
    batch = session_pb2.SampleBatch(seq=seq)
    markers = [m.id for m in config.markers]
    batch.mocap.marker_ids.extend(markers)
    for f in range(frames):
        batch.mocap.timestamps_s.append((seq * frames + f) / 480.0)
        for m in range(len(markers)):
            batch.mocap.positions_m.extend([0.1 * m + rng.gauss(0, 0.01) for _ in range(3)])
            batch.mocap.visible.append(rng.random() > 0.1)
    joints = [s.joint for s in config.sensors]
    batch.sensors.joints.extend(joints)
    for s in range(samples):
        batch.sensors.timestamps_s.append((seq * samples + s) / 1000.0)
        batch.sensors.raw.extend([float(rng.randint(100, 4000)) for _ in joints])
    return batch


class DataPlaneTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.calibd = Calibd(self.tmp.name)
        self.stub = api_grpc.CalibServiceStub(self.calibd.channel)

    def tearDown(self):
        self.calibd.stop()
        self.tmp.cleanup()

    def test_health_is_serving(self):
        health = health_pb2_grpc.HealthStub(self.calibd.channel)
        reply = health.Check(health_pb2.HealthCheckRequest())
        self.assertEqual(reply.status, health_pb2.HealthCheckResponse.SERVING)

    def test_create_upload_read_back_and_stats(self):
        md = self.calibd.metadata()
        robot = self.stub.CreateRobot(api.CreateRobotRequest(
            robot_id="py-hand", robot=robot_pb2.Robot(builtin_model="shadow_hand")), metadata=md)
        self.assertEqual(robot.name, "robots/py-hand")
        self.assertEqual(len(robot.config.sensors), 24)
        session = self.stub.CreateSession(api.CreateSessionRequest(
            parent=robot.name, session_id="s1",
            session=session_pb2.Session(kind=session_pb2.Session.TRACKING)), metadata=md)

        batches = [make_batch(robot.config, seq) for seq in range(6)]
        requests = [api.UploadSamplesRequest(session=session.name if i == 0 else "", batch=b)
                    for i, b in enumerate(batches)]
        acks = list(self.stub.UploadSamples(iter(requests), metadata=md))
        self.assertEqual([a.seq for a in acks], list(range(6)))
        self.assertEqual(acks[-1].mocap_frames, 1200)

        back = list(self.stub.ReadSamples(api.ReadSamplesRequest(session=session.name),
                                          metadata=md))
        self.assertEqual([b.SerializeToString() for b in back],
                         [b.SerializeToString() for b in batches])

        stats = self.stub.GetSession(api.GetSessionRequest(name=session.name),
                                     metadata=md).stats
        self.assertEqual(stats.mocap.count, 1200)
        self.assertEqual(stats.sensors.count, 2400)
        self.assertTrue(math.isclose(stats.mocap.effective_rate_hz, 480.0, rel_tol=1e-9))
        n = len(robot.config.markers)
        visible0 = sum(b.mocap.visible[f * n] for b in batches for f in range(200))
        self.assertEqual(stats.markers[0].visible_frames, visible0)
        raw0 = [b.sensors.raw[s * 24] for b in batches for s in range(400)]
        self.assertEqual(stats.joints[0].min_raw, min(raw0))
        self.assertEqual(stats.joints[0].max_raw, max(raw0))

    def test_imports_the_lab_files_on_the_server(self):
        """A C3D recording and a calibration.yaml, read by calibd itself."""
        import calib_client as cc
        from google.protobuf import json_format
        with open("models/shadow_hand/robot.json") as f:
            config = json.load(f)
        # The sample's points: markers 0 and 1 by label, the rest by index.
        for k, marker in enumerate(config["markers"]):
            if k < 2:
                marker["mocapLabel"] = "RFT1" if k == 0 else "rft2"
            else:
                marker["mocapIndex"] = k + 2
        client = cc.connect("127.0.0.1:" + self.calibd.port, token=self.calibd.token)
        with client:
            with open("formats/testdata/shadow/list_form.yaml", "rb") as f:
                yaml = f.read()
            tables = client.ImportManualCalibration(cc.ImportManualCalibrationRequest(
                config=json_format.ParseDict(config, cc.RobotConfig()), content=yaml,
                file_name="list_form.yaml"))
            self.assertGreater(len(tables.imported), 0)
            robot = client.CreateRobot(cc.CreateRobotRequest(
                robot_id="c3d-hand",
                robot=cc.Robot(builtin_model="shadow_hand", config=tables.config)))
            session = client.CreateSession(cc.CreateSessionRequest(
                parent=robot.name, session_id="s1",
                session=cc.Session(kind=cc.Session.TRACKING)))
            result = client.import_c3d(session.name, "tests/data/c3d/Eb015pr.c3d",
                                       chunk_bytes=50000)
            self.assertEqual(result.mocap_frames, 450)
            self.assertEqual(result.rate_hz, 50.0)
            self.assertEqual(len(result.matches), 25)
            self.assertEqual(result.next_seq, result.batches)
            # Repeating it from the same start stores nothing new.
            again = client.import_c3d(session.name, "tests/data/c3d/Eb015pr.c3d",
                                      start_seq=result.first_seq)
            self.assertEqual(again.duplicate_batches, result.batches)
            # A file that is not C3D: a clear error, nothing stored.
            with self.assertRaises(grpc.RpcError) as bad:
                client.import_c3d(session.name, b"not a c3d file" * 100)
            self.assertEqual(bad.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
            self.assertIn("mocap.c3d", bad.exception.details())
            status = client.GetUploadStatus(cc.GetUploadStatusRequest(session=session.name))
            self.assertEqual(status.next_seq, result.batches)
            self.assertEqual(status.mocap_frames, 450)

    def test_errors_carry_codes_and_field_names(self):
        with self.assertRaises(grpc.RpcError) as missing_token:
            self.stub.ListRobots(api.ListRobotsRequest())
        self.assertEqual(missing_token.exception.code(), grpc.StatusCode.UNAUTHENTICATED)
        with self.assertRaises(grpc.RpcError) as bad_id:
            self.stub.CreateRobot(api.CreateRobotRequest(
                robot_id="Bad_Id", robot=robot_pb2.Robot(builtin_model="shadow_hand")),
                metadata=self.calibd.metadata())
        self.assertEqual(bad_id.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("robot_id", bad_id.exception.details())


if __name__ == "__main__":
    unittest.main()
