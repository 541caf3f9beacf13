"""Session samples in column layout, read from calibctl's CSV files or built
from NumPy arrays, and split into SampleBatch messages for upload.

The batching is calibctl's (formats/batching.h) to the byte: the same tables
and batch size give the same batches, so an upload started by calibctl can be
resumed from Python and the other way round (the server recognises re-sent
batches as duplicates only when they are identical).

Example:
    mocap = read_mocap_csv("track.mocap.csv")            # millimetres
    sensors = read_sensors_csv("track.sensors.csv")
    batcher = Batcher(mocap, sensors)
    first = batcher.batch(0)                             # a cc.SampleBatch

    import numpy as np
    mocap = MocapData(["m1", "m2"], timestamps_s=t,      # t: (F,)
                      positions_m=p)                     # p: (F, 2, 3), NaN = not visible
"""
import math
from dataclasses import dataclass, field
from typing import Any, List, Optional, Sequence

from .calib.v1 import session_pb2

# calibctl's defaults and limits (formats/batching.{h,cc}).
DEFAULT_MOCAP_FRAMES_PER_BATCH = 1024
_SENSOR_SAMPLES_PER_MOCAP_FRAME = 4
_TARGET_BATCH_BYTES = 4 << 20


def _flat(values: Any, name: str) -> List[Any]:
    """A flat list from a NumPy array of any shape or a (nested) sequence."""
    if hasattr(values, "ravel"):  # NumPy, without importing it
        return values.ravel().tolist()
    out: List[Any] = []
    stack = [iter(values)]
    while stack:
        for item in stack[-1]:
            if isinstance(item, (str, bytes)):
                raise TypeError(f"{name}: expected numbers, got {item!r}")
            if hasattr(item, "__iter__"):
                stack.append(iter(item))
                break
            out.append(item)
        else:
            stack.pop()
    return out


def _check_length(name: str, values: Sequence[Any], expected: int, rule: str) -> None:
    if len(values) != expected:
        raise ValueError(f"{name}: {len(values)} values, must be {rule} = {expected}")


def _check_timestamps(name: str, timestamps: Sequence[float]) -> None:
    previous = -math.inf
    for i, t in enumerate(timestamps):
        if not math.isfinite(t) or t < previous:
            raise ValueError(f"{name}[{i}] = {t}: must be finite and non-decreasing")
        previous = t


@dataclass
class MocapData:
    """Mocap frames: the shape of cc.MocapBlock, for a whole session.

    positions_m: frames x markers x 3 metres, flat or nested or a NumPy array.
    visible: frames x markers booleans; when omitted, a marker is visible
    where its three coordinates are numbers and invisible where all three are
    NaN (some but not all NaN is an error). Invisible positions are stored as
    0, as the proto asks.
    """
    marker_ids: List[str]
    timestamps_s: Any
    positions_m: Any
    visible: Optional[Any] = None

    def __post_init__(self) -> None:
        self.marker_ids = [str(m) for m in self.marker_ids]
        if len(set(self.marker_ids)) != len(self.marker_ids):
            raise ValueError(f"marker_ids: {self.marker_ids} has duplicates, ids must be unique")
        self.timestamps_s = [float(t) for t in _flat(self.timestamps_s, "timestamps_s")]
        _check_timestamps("timestamps_s", self.timestamps_s)
        frames, markers = len(self.timestamps_s), len(self.marker_ids)
        positions = [float(p) for p in _flat(self.positions_m, "positions_m")]
        _check_length("positions_m", positions, frames * markers * 3, "frames x markers x 3")
        if self.visible is None:
            visible = []
            for cell in range(frames * markers):
                xyz = positions[cell * 3:cell * 3 + 3]
                missing = [math.isnan(v) for v in xyz]
                if any(missing) and not all(missing):
                    raise ValueError(f"positions_m: frame {cell // markers} marker "
                                     f"{self.marker_ids[cell % markers]!r} is {xyz}: x, y, z "
                                     "must be all numbers or all NaN")
                visible.append(not missing[0])
        else:
            visible = [bool(v) for v in _flat(self.visible, "visible")]
            _check_length("visible", visible, frames * markers, "frames x markers")
        for cell, seen in enumerate(visible):
            if not seen:
                positions[cell * 3:cell * 3 + 3] = (0.0, 0.0, 0.0)
        self.positions_m = positions
        self.visible = visible

    @property
    def frames(self) -> int:
        return len(self.timestamps_s)


@dataclass
class SensorData:
    """Joint sensor samples: the shape of cc.SensorBlock, for a whole session.

    raw: samples x joints raw counts, flat or nested or a NumPy array.
    """
    joints: List[str]
    timestamps_s: Any
    raw: Any

    def __post_init__(self) -> None:
        self.joints = [str(j) for j in self.joints]
        if len(set(self.joints)) != len(self.joints):
            raise ValueError(f"joints: {self.joints} has duplicates, joints must be unique")
        self.timestamps_s = [float(t) for t in _flat(self.timestamps_s, "timestamps_s")]
        _check_timestamps("timestamps_s", self.timestamps_s)
        self.raw = [float(v) for v in _flat(self.raw, "raw")]
        _check_length("raw", self.raw, len(self.timestamps_s) * len(self.joints),
                      "samples x joints")
        for i, v in enumerate(self.raw):
            if not math.isfinite(v):
                raise ValueError(f"raw: sample {i // len(self.joints)} joint "
                                 f"{self.joints[i % len(self.joints)]!r} is {v}: must be finite")

    @property
    def samples(self) -> int:
        return len(self.timestamps_s)


def _csv_rows(path: str):
    """(line number, cells) of a calibctl CSV file: '#' comments and blank
    lines skipped, cells stripped."""
    with open(path, newline="") as f:
        for number, line in enumerate(f, start=1):
            line = line.rstrip("\r\n")
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            yield number, [cell.strip() for cell in line.split(",")]


def _csv_header(path: str, rows) -> List[str]:
    try:
        number, header = next(rows)
    except StopIteration:
        raise ValueError(f"{path}: no header line") from None
    if header[0] != "timestamp_s":
        raise ValueError(f"{path}:{number}: first column is {header[0]!r}, must be 'timestamp_s'")
    return header


def _number(path: str, number: int, column: str, cell: str) -> float:
    try:
        return float(cell)
    except ValueError:
        raise ValueError(f"{path}:{number}: column {column!r}: not a number: {cell!r}") from None


def read_mocap_csv(path: str, unit: str = "mm") -> MocapData:
    """Reads calibctl's mocap CSV (README "CSV formats"): timestamp_s, then
    <id>.x,<id>.y,<id>.z per marker, in millimetres ("mm") or metres ("m");
    empty or "nan" cells are an invisible marker."""
    divisors = {"mm": 1000.0, "m": 1.0}
    if unit not in divisors:
        raise ValueError(f"unit: {unit!r}, must be 'mm' or 'm'")
    divisor = divisors[unit]
    rows = _csv_rows(path)
    header = _csv_header(path, rows)
    if (len(header) - 1) % 3 != 0:
        raise ValueError(f"{path}: {len(header) - 1} coordinate columns, must be 3 per marker")
    ids = []
    for m in range((len(header) - 1) // 3):
        names = header[1 + 3 * m:4 + 3 * m]
        marker = names[0].rpartition(".")[0]
        if names != [f"{marker}.x", f"{marker}.y", f"{marker}.z"]:
            raise ValueError(f"{path}: columns {names} must be <id>.x,<id>.y,<id>.z")
        ids.append(marker)
    timestamps, positions = [], []
    for number, cells in rows:
        if len(cells) != len(header):
            raise ValueError(f"{path}:{number}: {len(cells)} cells, the header has {len(header)}")
        timestamps.append(_number(path, number, "timestamp_s", cells[0]))
        for column, cell in zip(header[1:], cells[1:]):
            if cell == "" or cell.lower() == "nan":
                positions.append(math.nan)
            else:
                positions.append(_number(path, number, column, cell) / divisor)
    return MocapData(ids, timestamps, positions)


def read_sensors_csv(path: str) -> SensorData:
    """Reads calibctl's sensor CSV: timestamp_s, then one raw-count column per
    joint; every cell is required."""
    rows = _csv_rows(path)
    header = _csv_header(path, rows)
    timestamps, raw = [], []
    for number, cells in rows:
        if len(cells) != len(header):
            raise ValueError(f"{path}:{number}: {len(cells)} cells, the header has {len(header)}")
        timestamps.append(_number(path, number, "timestamp_s", cells[0]))
        raw += [_number(path, number, column, cell) for column, cell in zip(header[1:], cells[1:])]
    return SensorData(header[1:], timestamps, raw)


@dataclass
class Batcher:
    """Deterministic split of a session into batches (calibctl's contract).

    Batch i holds mocap frames [i*F//B, (i+1)*F//B) and sensor samples
    [i*S//B, (i+1)*S//B); B is the smallest count keeping every batch within
    mocap_frames_per_batch frames, 4x that many samples and ~4 MiB encoded.
    """
    mocap: Optional[MocapData] = None
    sensors: Optional[SensorData] = None
    mocap_frames_per_batch: int = DEFAULT_MOCAP_FRAMES_PER_BATCH
    batch_count: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        per_batch = max(1, int(self.mocap_frames_per_batch))
        frames = self.mocap.frames if self.mocap else 0
        samples = self.sensors.samples if self.sensors else 0
        if frames + samples == 0:
            return
        markers = len(self.mocap.marker_ids) if self.mocap else 0
        joints = len(self.sensors.joints) if self.sensors else 0
        size = frames * (8 + markers * 13) + samples * (8 + joints * 4)
        ceil = lambda a, b: -(-a // b)  # noqa: E731
        self.batch_count = max(1, ceil(frames, per_batch),
                               ceil(samples, per_batch * _SENSOR_SAMPLES_PER_MOCAP_FRAME),
                               ceil(size, _TARGET_BATCH_BYTES))

    def _rows(self, seq: int, count: int):
        return seq * count // self.batch_count, (seq + 1) * count // self.batch_count

    def batch(self, seq: int) -> session_pb2.SampleBatch:
        if not 0 <= seq < self.batch_count:
            raise IndexError(f"seq {seq} outside [0, {self.batch_count})")
        batch = session_pb2.SampleBatch(seq=seq)
        if self.mocap:
            begin, end = self._rows(seq, self.mocap.frames)
            if end > begin:
                m = len(self.mocap.marker_ids)
                block = batch.mocap
                block.marker_ids.extend(self.mocap.marker_ids)
                block.timestamps_s.extend(self.mocap.timestamps_s[begin:end])
                block.positions_m.extend(self.mocap.positions_m[begin * m * 3:end * m * 3])
                block.visible.extend(self.mocap.visible[begin * m:end * m])
        if self.sensors:
            begin, end = self._rows(seq, self.sensors.samples)
            if end > begin:
                j = len(self.sensors.joints)
                block = batch.sensors
                block.joints.extend(self.sensors.joints)
                block.timestamps_s.extend(self.sensors.timestamps_s[begin:end])
                block.raw.extend(self.sensors.raw[begin * j:end * j])
        return batch
