"""calib_client: the Python client of calibd (docs/python.md).

One namespace for the calib.v1 API: every request and response message, enum
and enum value of the four proto modules (cc.CreateRobotRequest, cc.Session,
cc.Session.TRACKING, cc.STAGE_DONE, cc.JOINT_OK, ...), the service stubs
(cc.CalibServiceStub, cc.HealthStub) and the health messages. The generated
modules stay reachable as cc.robot_pb2, cc.session_pb2, cc.calibration_pb2,
cc.calib_service_pb2 (+ _pb2_grpc), cc.health_pb2 (+ _pb2_grpc), or as
calib_client.calib.v1.<module>.

On top, only what saves real work: connect() (a channel whose calls carry the
token), Client.upload / upload_csv (calibctl's batching and resume),
Client.wait_for_calibration (WatchCalibration to the end).
"""
from ._api import *  # noqa: F401,F403
from ._api import __all__ as _api_names
from .calib.v1 import (calib_service_pb2, calib_service_pb2_grpc, calibration_pb2,
                       robot_pb2, session_pb2)
from .client import CalibrationFailed, Client, check_token, connect
from .grpc_health.v1 import health_pb2, health_pb2_grpc
from .samples import Batcher, MocapData, SensorData, read_mocap_csv, read_sensors_csv
from .upload import UploadError, UploadOptions, UploadProgress, UploadResult

__all__ = list(_api_names) + [
    "calib_service_pb2", "calib_service_pb2_grpc", "calibration_pb2", "robot_pb2", "session_pb2",
    "health_pb2", "health_pb2_grpc",
    "CalibrationFailed", "Client", "check_token", "connect",
    "Batcher", "MocapData", "SensorData", "read_mocap_csv", "read_sensors_csv",
    "UploadError", "UploadOptions", "UploadProgress", "UploadResult",
]
