// libFuzzer target for the C3D reader (scripts/fuzz-c3d.sh builds it with
// clang, ASan and UBSan, and runs it on calib/io/fuzz/c3d_corpus).
//
// Any input must return: an INVALID_ARGUMENT status with a message naming
// the file, or a C3dFile whose arrays agree with its counts, whose positions
// are finite (0 where invalid), and whose decoded size stays within the
// reader's cap. A crash, a sanitizer report or a failed CALIB_CHECK here is a
// bug in the reader.
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "absl/strings/match.h"
#include "calib/check.h"
#include "calib/io/c3d.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view bytes(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<calib::io::C3dFile> file = calib::io::ReadC3d(bytes, "fuzz.c3d");
  if (!file.ok()) {
    CALIB_CHECK(file.status().code() == absl::StatusCode::kInvalidArgument) << file.status();
    CALIB_CHECK(absl::StartsWith(file.status().message(), "fuzz.c3d: ")) << file.status();
    return 0;
  }
  const int64_t frames = file->frames, points = file->points();
  CALIB_CHECK(frames >= 0 && points >= 0 && points <= 65535);
  CALIB_CHECK(file->valid.size() == static_cast<size_t>(frames * points));
  CALIB_CHECK(file->positions_m.size() == file->valid.size() * 3);
  CALIB_CHECK(file->descriptions.size() == file->labels.size());
  CALIB_CHECK(file->positions_m.size() * sizeof(float) <= 4 * size + (1 << 20))
      << file->positions_m.size() << " floats from " << size << " bytes";
  CALIB_CHECK(std::isfinite(file->rate_hz) && file->rate_hz > 0) << file->rate_hz;
  CALIB_CHECK(file->metres_per_unit == 0.001 || file->metres_per_unit == 0.01 ||
              file->metres_per_unit == 1)
      << file->metres_per_unit;
  CALIB_CHECK(file->first_frame >= 1);
  for (int64_t i = 0; i < frames * points; ++i) {
    for (int k = 0; k < 3; ++k) {
      const float v = file->positions_m[i * 3 + k];
      CALIB_CHECK(std::isfinite(v)) << "position " << i;
      CALIB_CHECK(file->valid[i] || v == 0) << "invalid point " << i << " at " << v;
    }
  }
  for (const calib::io::C3dParameter& p : file->parameters) {
    CALIB_CHECK(p.type == -1 || p.type == 1 || p.type == 2 || p.type == 4) << p.type;
    CALIB_CHECK(p.file_offset >= 512 && p.file_offset < static_cast<int64_t>(size));
    CALIB_CHECK(p.dimensions.size() <= 7);
  }
  return 0;
}
