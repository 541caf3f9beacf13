"""A connection to calibd whose every call carries the bearer token, with the
helpers that save real work: uploading a session with resume, importing a C3D
file (streamed in chunks), and waiting for a calibration job.

Example:
    import calib_client as cc
    with cc.connect("127.0.0.1:50051", token_file="calib.db.admin-token") as client:
        print(client.ListRobots(cc.ListRobotsRequest()))
"""
import collections
import os
import time
from typing import Callable, Optional, Union

import grpc

from .calib.v1 import calib_service_pb2, calib_service_pb2_grpc, calibration_pb2
from .grpc_health.v1 import health_pb2_grpc
from .samples import DEFAULT_MOCAP_FRAMES_PER_BATCH, Batcher, MocapData, SensorData
from .samples import read_mocap_csv, read_sensors_csv
from .upload import UploadOptions, UploadProgress, UploadResult, upload_batches

DEFAULT_SERVER = "localhost:50051"
_TERMINAL = (calibration_pb2.Calibration.SUCCEEDED, calibration_pb2.Calibration.FAILED,
             calibration_pb2.Calibration.CANCELLED)


def check_token(token: str) -> str:
    """The token without surrounding whitespace (token files end in a newline);
    anything else outside printable ASCII is refused here, naming the
    character, rather than by gRPC's metadata check mid-call."""
    token = token.strip()
    if not token:
        raise ValueError("token: empty")
    for i, c in enumerate(token):
        if not "\x21" <= c <= "\x7e":
            raise ValueError(f"token: character {c!r} at position {i} is not allowed "
                             "(a token is printable ASCII without spaces)")
    return token


class _CallDetails(collections.namedtuple(
        "_CallDetails", ("method", "timeout", "metadata", "credentials", "wait_for_ready",
                         "compression")), grpc.ClientCallDetails):
    pass


class _TokenInterceptor(grpc.UnaryUnaryClientInterceptor, grpc.UnaryStreamClientInterceptor,
                        grpc.StreamUnaryClientInterceptor, grpc.StreamStreamClientInterceptor):
    """Adds `authorization: Bearer <token>` to every call."""

    def __init__(self, token: str):
        self._header = ("authorization", "Bearer " + token)

    def _details(self, details):
        return _CallDetails(details.method, details.timeout,
                            list(details.metadata or ()) + [self._header], details.credentials,
                            details.wait_for_ready, details.compression)

    def intercept_unary_unary(self, continuation, details, request):
        return continuation(self._details(details), request)

    def intercept_unary_stream(self, continuation, details, request):
        return continuation(self._details(details), request)

    def intercept_stream_unary(self, continuation, details, request_iterator):
        return continuation(self._details(details), request_iterator)

    def intercept_stream_stream(self, continuation, details, request_iterator):
        return continuation(self._details(details), request_iterator)


class CalibrationFailed(Exception):
    """wait_for_calibration's job ended FAILED or CANCELLED; `calibration` is
    its last state (error_code, error_message, current_stage)."""

    def __init__(self, calibration: calibration_pb2.Calibration):
        state = calibration_pb2.Calibration.State.Name(calibration.state)
        stage = calibration_pb2.CalibrationStage.Name(calibration.current_stage)
        super().__init__(f"{calibration.name} {state} in {stage}: {calibration.error_message}")
        self.calibration = calibration


class Client(calib_service_pb2_grpc.CalibServiceStub):
    """CalibService's RPCs as methods (client.CreateRobot(request, timeout=10)),
    `health` (the gRPC health service), and the helpers below."""

    def __init__(self, channel: grpc.Channel):
        super().__init__(channel)
        self.channel = channel
        self.health = health_pb2_grpc.HealthStub(channel)

    def close(self) -> None:
        self.channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def upload(self, session: str, mocap: Optional[MocapData] = None,
               sensors: Optional[SensorData] = None, *,
               mocap_frames_per_batch: int = DEFAULT_MOCAP_FRAMES_PER_BATCH,
               seal: bool = False,
               on_progress: Optional[Callable[[UploadProgress], None]] = None,
               options: Optional[UploadOptions] = None) -> UploadResult:
        """Uploads a session's samples (calibctl upload's batching, acks and
        resume; upload.py has the contract); `seal` seals it afterwards."""
        batcher = Batcher(mocap, sensors, mocap_frames_per_batch)
        result = upload_batches(self, session, batcher, options or UploadOptions(), on_progress)
        if seal:
            self.SealSession(calib_service_pb2.SealSessionRequest(name=session))
        return result

    def upload_csv(self, session: str, mocap_csv: Optional[str] = None,
                   sensors_csv: Optional[str] = None, *, unit: str = "mm",
                   **kwargs) -> UploadResult:
        """upload() from calibctl's CSV files (README "CSV formats"); the
        same files and batch size give calibctl's batches, so either tool can
        resume the other's upload."""
        mocap = read_mocap_csv(mocap_csv, unit) if mocap_csv else None
        sensors = read_sensors_csv(sensors_csv) if sensors_csv else None
        return self.upload(session, mocap, sensors, **kwargs)

    def import_c3d(self, session: str, c3d: Union[str, bytes, os.PathLike], *,
                   start_seq: Optional[int] = None, allow_missing_markers: bool = False,
                   mocap_frames_per_batch: int = DEFAULT_MOCAP_FRAMES_PER_BATCH,
                   chunk_bytes: int = 1 << 20,
                   timeout_s: Optional[float] = None) -> calib_service_pb2.ImportMocapResponse:
        """Imports a C3D recording (a path, or the file's bytes) into an open
        session with ImportMocap: the server maps its points to the robot's
        markers and stores exactly the batches `calibctl upload --mocap`
        would. Nothing is stored if the file does not read, map or check. If
        it is interrupted, the same call with the `start_seq` of the first
        try (ImportMocapResponse.first_seq, or as the error says) completes it."""
        if isinstance(c3d, (bytes, bytearray)):
            data, name = bytes(c3d), "mocap.c3d"
        else:
            with open(c3d, "rb") as f:
                data = f.read()
            name = os.path.basename(os.fspath(c3d))

        def requests():
            header = calib_service_pb2.ImportMocapRequest(
                session=session, format=calib_service_pb2.ImportMocapRequest.C3D,
                file_name=name, allow_missing_markers=allow_missing_markers,
                mocap_frames_per_batch=mocap_frames_per_batch)
            if start_seq is not None:
                header.start_seq = start_seq
            header.chunk = data[:chunk_bytes]
            yield header
            for offset in range(chunk_bytes, len(data), chunk_bytes):
                yield calib_service_pb2.ImportMocapRequest(chunk=data[offset:offset + chunk_bytes])

        return self.ImportMocap(requests(), timeout=timeout_s)

    def wait_for_calibration(
            self, calibration: Union[str, calibration_pb2.Calibration], *,
            timeout_s: Optional[float] = None,
            on_update: Optional[Callable[[calibration_pb2.Calibration], None]] = None,
            check: bool = True, max_reconnects: int = 3) -> calibration_pb2.Calibration:
        """Follows WatchCalibration until the job is SUCCEEDED, FAILED or
        CANCELLED and returns that last state; `on_update` sees every message.
        A dropped stream (UNAVAILABLE, e.g. calibd restarting) is watched
        again, up to `max_reconnects` times. With `check`, a job that did not
        succeed raises CalibrationFailed; past `timeout_s`, grpc.RpcError
        DEADLINE_EXCEEDED."""
        name = calibration if isinstance(calibration, str) else calibration.name
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        last = None
        reconnects = 0
        while last is None or last.state not in _TERMINAL:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                for update in self.WatchCalibration(
                        calib_service_pb2.WatchCalibrationRequest(name=name), timeout=remaining):
                    last = update
                    if on_update is not None:
                        on_update(update)
                if last is None or last.state not in _TERMINAL:
                    last = self.GetCalibration(calib_service_pb2.GetCalibrationRequest(name=name),
                                               timeout=remaining)
            except grpc.RpcError as e:
                if e.code() != grpc.StatusCode.UNAVAILABLE or reconnects >= max_reconnects:
                    raise
                reconnects += 1
                time.sleep(min(2.0 ** reconnects, 10.0))
        if check and last.state != calibration_pb2.Calibration.SUCCEEDED:
            raise CalibrationFailed(last)
        return last


def connect(address: Optional[str] = None, *, token: Optional[str] = None,
            token_file: Optional[str] = None, ca_cert: Optional[str] = None) -> Client:
    """A Client for calibd at `address` (default $CALIB_SERVER, else
    localhost:50051). The token: `token`, else the contents of `token_file`,
    else $CALIB_TOKEN, else $CALIB_TOKEN_FILE's (as calibctl); none: calls
    go without one. `ca_cert`: a PEM root certificate file (default
    $CALIB_CA_CERT) for TLS; unset: plaintext."""
    address = address or os.environ.get("CALIB_SERVER") or DEFAULT_SERVER
    token_file = token_file if token is None else None
    if token is None and token_file is None:
        token = os.environ.get("CALIB_TOKEN")
        if token is None:
            token_file = os.environ.get("CALIB_TOKEN_FILE")
    if token is None and token_file is not None:
        with open(os.path.expanduser(token_file)) as f:
            token = f.read()
    if token is not None:
        token = check_token(token)
    ca_cert = ca_cert or os.environ.get("CALIB_CA_CERT")
    if ca_cert:
        with open(os.path.expanduser(ca_cert), "rb") as f:
            channel = grpc.secure_channel(address, grpc.ssl_channel_credentials(f.read()))
    else:
        channel = grpc.insecure_channel(address)
    if token is not None:
        channel = grpc.intercept_channel(channel, _TokenInterceptor(token))
    return Client(channel)
