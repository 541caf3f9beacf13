// Reading C3D motion-capture files (https://www.c3d.org, "The C3D File
// Format User Guide"): the 3D point data with their labels, units and rate.
//
// A C3D file is a sequence of 512-byte blocks:
//   - block 1, the header: the parameter section's block (byte 1) and the key
//     0x50 (byte 2), then 16-bit words: points, analog values per frame,
//     first/last frame, POINT:SCALE (float; negative = float data), the data
//     start block, analog samples per channel and frame, the frame rate;
//   - the parameter section: 4 bytes (reserved, key, block count, processor:
//     84 Intel, 85 DEC, 86 MIPS) and group/parameter records chained by
//     "offset to next" words, the chain ending at a zero offset or a record
//     with name length 0;
//   - the data: per frame, each point as X Y Z and a residual/camera word
//     (int16 times |scale|, or float32), then the frame's analog samples.
// Numbers are in the processor's byte order: Intel and DEC little-endian,
// MIPS big-endian; DEC floats are VAX F floats (16-bit halves swapped,
// exponent bias 128: the IEEE reading is 4 times too large).
//
// Contract:
//   - Positions come out in metres (POINT:UNITS "mm", "cm" or "m", any case;
//     other units are an INVALID_ARGUMENT error). A point is invalid in a
//     frame when its fourth word is negative or a coordinate is not a finite
//     float in metres (NaN, or a huge scale); invalid points have position 0.
//   - The header decides the data layout (points, analog values per frame,
//     scale, data start, frame rate); parameters that disagree with it give a
//     warning. TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD give the frame
//     range when present (files longer than 65535 frames need them).
//   - A file without parameters (e.g. PhaseSpace exports: a parameter
//     section with no records) reads from the header alone: labels are empty
//     strings, units are assumed mm, and `warnings` says so.
//   - A corrupt parameter record (bad name, negative or too small offset,
//     unknown type, data past the section, which ends where the point data
//     start) ends the parameter chain: the
//     records before it are kept and a warning names its byte offset. The
//     same for an offset that points past the parameter section. The point
//     data do not depend on the parameters beyond labels and units, so they
//     still read.
//   - Everything else that does not add up is an INVALID_ARGUMENT error
//     naming the file, the byte offset or field, and the problem: a missing
//     0x50 key, an unknown processor type, a data section that ends before
//     the header's frames do, counts whose product overflows.
//   - Every length, offset and count is checked against the input before it
//     is used, so a small file cannot make the reader allocate much: point
//     data decode to at most 4 bytes per input byte (plus 1 MiB), parameter
//     values to at most 8 bytes per byte of their record, and at most 65536
//     parameter records are read.
//   - Nothing throws; the input is never trusted.
//
// Example:
//   absl::StatusOr<calib::io::C3dFile> c3d = calib::io::ReadC3dFile("walk.c3d");
//   if (!c3d.ok()) return c3d.status();
//   for (const std::string& w : c3d->warnings) std::cerr << "warning: " << w << "\n";
//   std::cout << c3d->frames << " frames at " << c3d->rate_hz << " Hz, point 1 is "
//             << c3d->labels[0] << " at x = " << c3d->Position(0, 0)[0] << " m\n";
#ifndef CALIB_IO_C3D_H_
#define CALIB_IO_C3D_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace calib::io {

// The byte order and float format of a file (parameter section byte 4).
enum class C3dProcessor { kIntel = 84, kDec = 85, kMips = 86 };

// "Intel", "DEC" or "MIPS".
absl::string_view C3dProcessorName(C3dProcessor processor);

// Files larger than this are refused by ReadC3dFile (2 GiB).
inline constexpr int64_t kMaxC3dFileBytes = int64_t{1} << 31;

// One parameter record of the parameter section.
struct C3dParameter {
  // Group and parameter names as in the file (C3D names are upper case);
  // `group` is empty when no group record has the parameter's group id.
  std::string group;
  std::string name;
  std::string description;
  bool locked = false;
  // -1 char, 1 byte, 2 int16, 4 float.
  int type = 0;
  // As stored; for char data dimensions[0] is the length of each string.
  std::vector<int> dimensions;
  // Numeric data (byte, int16, float) in file order, first dimension fastest.
  // Bytes and int16 are signed, as stored; see UnsignedAt().
  std::vector<double> numbers;
  // Char data: one string per element of dimensions[1..] (the whole data as
  // one string for 0 or 1 dimensions), trailing blanks and NULs removed.
  std::vector<std::string> strings;
  // Byte offset of the record in the file, for messages.
  int64_t file_offset = 0;

  // numbers[i] read as an unsigned 16-bit (int16) or 8-bit (byte) value:
  // counts such as POINT:USED and POINT:FRAMES are stored that way.
  double UnsignedAt(size_t i) const;
};

// What ReadC3d found: the points of every frame and where they came from.
struct C3dFile {
  // One per point, trimmed (POINT:LABELS, LABELS2, ...); empty strings when
  // the file does not name its points (see `labels_from_file`).
  std::vector<std::string> labels;
  // One per point (POINT:DESCRIPTIONS, DESCRIPTIONS2, ...), trimmed; may be empty.
  std::vector<std::string> descriptions;
  bool labels_from_file = false;

  int64_t frames = 0;
  // Number of the first frame (1-based, as in the file): frame i of the data
  // was recorded at (first_frame - 1 + i) / rate_hz seconds.
  int64_t first_frame = 1;
  double rate_hz = 0;
  // Frame-major [frame][point][x,y,z], metres; 0 where invalid.
  std::vector<float> positions_m;
  // Frame-major [frame][point]: 1 when the point is valid in that frame.
  std::vector<uint8_t> valid;

  // POINT:UNITS as read (trimmed; "" when absent) and its size in metres.
  std::string units;
  double metres_per_unit = 0.001;
  C3dProcessor processor = C3dProcessor::kIntel;
  // True when the point data are float32; false for int16 times `|point_scale|`.
  bool float_data = false;
  // Header POINT:SCALE (in `units`; negative for float data).
  double point_scale = 0;
  // Analog channels (skipped, not decoded), their samples per channel and
  // 3D frame, and the analog values per frame (header word 3).
  int analog_channels = 0;
  int analog_samples_per_frame = 0;
  int analog_values_per_frame = 0;

  // False when the file has no parameter records at all.
  bool has_parameters = false;
  std::vector<C3dParameter> parameters;
  // Everything read but doubtful, one sentence each.
  std::vector<std::string> warnings;

  int64_t points() const { return static_cast<int64_t>(labels.size()); }
  // The x, y, z of `point` in `frame` (0-based), metres.
  const float* Position(int64_t frame, int64_t point) const {
    return &positions_m[(frame * points() + point) * 3];
  }
  bool Valid(int64_t frame, int64_t point) const { return valid[frame * points() + point] != 0; }
  // The first parameter GROUP:NAME (case-insensitive), or nullptr.
  const C3dParameter* FindParameter(absl::string_view group, absl::string_view name) const;
};

// Parses a whole C3D file held in `bytes`; `file_name` only appears in
// messages ("walk.c3d: byte 5771: ...").
absl::StatusOr<C3dFile> ReadC3d(absl::string_view bytes, absl::string_view file_name);

// Reads `path` (at most kMaxC3dFileBytes) and parses it. NOT_FOUND when the
// file does not exist.
absl::StatusOr<C3dFile> ReadC3dFile(const std::string& path);

}  // namespace calib::io

#endif  // CALIB_IO_C3D_H_
