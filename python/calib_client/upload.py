"""UploadSamples with calibctl's contract (client/uploader.h), from Python.

- Every upload first asks GetUploadStatus what the session holds (this also
  checks the session and the token before streaming).
- At most `window` batches are in flight; the server acknowledges each one
  once it is durably committed, in order. An ack with another seq fails the
  upload (DATA_LOSS).
- Without `resume`, every batch from seq 0 is sent; batches the session
  already holds come back as duplicates and store nothing. With `resume`, the
  upload starts one batch before the server's next_seq, so the server checks
  (as a duplicate) that this is the same data; a different file or batch size
  fails there instead of appending mismatched data.
- A dropped connection (UNAVAILABLE) resumes the same way, up to
  `max_attempts` streams, waiting `retry_backoff_s` (doubling) in between.
- A stream without any ack for `ack_timeout_s` is cancelled (DEADLINE_EXCEEDED).
- `on_progress(UploadProgress)` runs on the calling thread after every ack; an
  exception it raises cancels the stream and propagates (what has been acked
  stays committed; resume later).
"""
import threading
import time
from dataclasses import dataclass
from typing import Callable, Optional

import grpc

from .calib.v1 import calib_service_pb2, session_pb2
from .samples import Batcher


@dataclass
class UploadProgress:
    first_seq: int = 0        # where this upload started
    total_batches: int = 0
    next_seq: int = 0         # batches below it are committed
    acked_batches: int = 0    # acks in this upload, duplicates included
    duplicates: int = 0
    session_mocap_frames: int = 0
    session_sensor_samples: int = 0
    elapsed_s: float = 0.0


@dataclass
class UploadResult:
    first_seq: int = 0
    total_batches: int = 0
    acked_batches: int = 0
    duplicates: int = 0
    # Frames and samples stored by this upload (acked, not duplicate).
    committed_mocap_frames: int = 0
    committed_sensor_samples: int = 0
    # Session totals at the end.
    session_mocap_frames: int = 0
    session_sensor_samples: int = 0
    attempts: int = 0         # streams opened (1 unless the connection dropped)
    elapsed_s: float = 0.0


class UploadError(Exception):
    """An upload that ended early. `code` is the grpc.StatusCode, `committed`
    how many of the upload's batches the session holds (resume from there)."""

    def __init__(self, code: grpc.StatusCode, details: str, committed: int, total: int):
        super().__init__(f"{code.name}: {details} ({committed} of {total} batches committed)")
        self.code = code
        self.details = details
        self.committed = committed
        self.total = total


class _StreamFailed(Exception):
    def __init__(self, code: grpc.StatusCode, details: str):
        super().__init__(details)
        self.code = code
        self.details = details


@dataclass
class UploadOptions:
    # Keep it at least calibd's own window (8): calibd may hold acks until
    # that many batches are in flight.
    window: int = 8
    resume: bool = False
    max_attempts: int = 3
    retry_backoff_s: float = 1.0
    status_timeout_s: float = 30.0
    ack_timeout_s: float = 60.0

    def validate(self) -> None:
        for name, ok, rule in (("window", self.window >= 1, ">= 1"),
                               ("max_attempts", self.max_attempts >= 1, ">= 1"),
                               ("retry_backoff_s", self.retry_backoff_s >= 0, ">= 0"),
                               ("status_timeout_s", self.status_timeout_s > 0, "> 0"),
                               ("ack_timeout_s", self.ack_timeout_s > 0, "> 0")):
            if not ok:
                raise ValueError(f"UploadOptions.{name} = {getattr(self, name)}: must be {rule}")


def upload_batches(stub, session: str, batcher: Batcher, options: UploadOptions,
                   on_progress: Optional[Callable[[UploadProgress], None]] = None
                   ) -> UploadResult:
    """Uploads batcher's batches [0, batch_count) into `session` (a resource
    name) through `stub` (a CalibServiceStub whose channel carries the token)."""
    options.validate()
    started = time.monotonic()
    total = batcher.batch_count
    result = UploadResult(total_batches=total)
    progress = UploadProgress(total_batches=total)
    backoff = options.retry_backoff_s
    initial = None
    for attempt in range(1, options.max_attempts + 1):
        result.attempts = attempt
        try:
            status = stub.GetUploadStatus(
                calib_service_pb2.GetUploadStatusRequest(session=session),
                timeout=options.status_timeout_s)
        except grpc.RpcError as e:
            if e.code() == grpc.StatusCode.UNAVAILABLE and attempt < options.max_attempts:
                time.sleep(backoff)
                backoff *= 2
                continue
            raise UploadError(e.code(), e.details(), progress.next_seq, total) from e
        continuing = options.resume or attempt > 1
        if continuing and status.next_seq > total:
            raise UploadError(grpc.StatusCode.FAILED_PRECONDITION,
                              f"{session} already holds {status.next_seq} batches but this "
                              f"upload has only {total} (different data or batch size than "
                              "the first upload?)", status.next_seq, total)
        if initial is None:
            initial = (status.mocap_frames, status.sensor_samples)
            result.session_mocap_frames, result.session_sensor_samples = initial
        if (continuing and status.next_seq == total
                and status.state == session_pb2.Session.SEALED):
            result.first_seq = progress.first_seq = progress.next_seq = total
            break  # complete and read-only: nothing to send
        # One batch before what the server has: the overlap is checked.
        start = max(0, status.next_seq - 1) if continuing else 0
        if attempt == 1:
            result.first_seq = progress.first_seq = progress.next_seq = start
        if start >= total:
            break
        try:
            _stream(stub, session, batcher, start, options, started, progress, result,
                    on_progress)
            break
        except _StreamFailed as e:
            committed = max(status.next_seq, progress.next_seq)
            if e.code != grpc.StatusCode.UNAVAILABLE or attempt >= options.max_attempts:
                raise UploadError(e.code, e.details, committed, total) from None
            time.sleep(backoff)
            backoff *= 2
    # At least what the non-duplicate acks carried; more when an ack was lost
    # to a dropped connection and the re-sent batch came back as a duplicate.
    result.committed_mocap_frames = max(result.committed_mocap_frames,
                                        result.session_mocap_frames - initial[0])
    result.committed_sensor_samples = max(result.committed_sensor_samples,
                                          result.session_sensor_samples - initial[1])
    result.elapsed_s = time.monotonic() - started
    return result


def _stream(stub, session, batcher, start, options, started, progress, result, on_progress):
    """One UploadSamples stream sending [start, batch_count)."""
    end = batcher.batch_count
    lock = threading.Condition()
    state = {"next_ack": start, "stop": False}
    in_flight = []  # (mocap frames, sensor samples) per unacknowledged batch

    def requests():
        # Runs on gRPC's sending thread; blocks while the window is full.
        for seq in range(start, end):
            with lock:
                lock.wait_for(lambda: state["stop"] or seq - state["next_ack"] < options.window)
                if state["stop"]:
                    return
            batch = batcher.batch(seq)
            with lock:
                in_flight.append((len(batch.mocap.timestamps_s), len(batch.sensors.timestamps_s)))
            yield calib_service_pb2.UploadSamplesRequest(
                session=session if seq == start else "", batch=batch)

    call = stub.UploadSamples(requests())
    # A blocking read has no timeout of its own: a timer cancels the call
    # when acks stop coming, restarted at every ack.
    timed_out = threading.Event()

    def expire():
        timed_out.set()
        call.cancel()

    timer = threading.Timer(options.ack_timeout_s, expire)
    timer.start()
    try:
        for ack in call:
            timer.cancel()
            with lock:
                expected = state["next_ack"]
                if not in_flight or ack.seq != expected:
                    call.cancel()
                    raise _StreamFailed(grpc.StatusCode.DATA_LOSS,
                                        f"server acknowledged batch {ack.seq}, expected {expected}")
                frames, samples = in_flight.pop(0)
                state["next_ack"] = expected + 1
                lock.notify_all()
            result.acked_batches += 1
            if ack.duplicate:
                result.duplicates += 1
            else:
                result.committed_mocap_frames += frames
                result.committed_sensor_samples += samples
            result.session_mocap_frames = ack.mocap_frames
            result.session_sensor_samples = ack.sensor_samples
            progress.next_seq = expected + 1
            progress.acked_batches = result.acked_batches
            progress.duplicates = result.duplicates
            progress.session_mocap_frames = ack.mocap_frames
            progress.session_sensor_samples = ack.sensor_samples
            progress.elapsed_s = time.monotonic() - started
            if on_progress is not None:
                on_progress(progress)
            timer = threading.Timer(options.ack_timeout_s, expire)
            timer.start()
    except grpc.RpcError as e:
        if timed_out.is_set():
            raise _StreamFailed(grpc.StatusCode.DEADLINE_EXCEEDED,
                                f"no acknowledgement from the server for "
                                f"{options.ack_timeout_s} s while waiting for batch "
                                f"{state['next_ack']}") from None
        raise _StreamFailed(e.code(), e.details()) from None
    except BaseException:
        call.cancel()  # on_progress raised (or KeyboardInterrupt): end the stream
        raise
    finally:
        timer.cancel()
        with lock:
            state["stop"] = True
            lock.notify_all()
    if state["next_ack"] < end:
        raise _StreamFailed(grpc.StatusCode.DATA_LOSS,
                            f"server ended the upload after batch {state['next_ack'] - 1} "
                            "without an error")
