#include "calib/io/c3d.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <optional>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/check.h"
#include "calib/io/c3d_internal.h"

namespace calib::io {
namespace {

using internal::CheckedMul;
using internal::Decoder;
using internal::kBlockBytes;

constexpr int kKey = 0x50;
// Decoded output per input byte, plus slack: a small file cannot make the
// reader allocate much.
constexpr int64_t kMaxDecodedPerInputByte = 4;
constexpr int64_t kDecodedSlackBytes = int64_t{1} << 20;
constexpr double kMaxFloat = std::numeric_limits<float>::max();

bool Near(double a, double b) { return std::abs(a - b) <= 1e-5 * std::max(1.0, std::abs(b)); }

// The header fields, as 16-bit words and floats in the file's order.
struct Header {
  int points = 0;
  int analog_values = 0;
  int64_t first_frame = 0;
  int64_t last_frame = 0;
  double scale = 0;
  int64_t data_start_block = 0;
  int analog_samples = 0;
  double rate_hz = 0;
};

// One parse; the methods fill `file_` in order.
class Reader {
 public:
  Reader(absl::string_view bytes, absl::string_view file_name)
      : data_(reinterpret_cast<const uint8_t*>(bytes.data())),
        size_(static_cast<int64_t>(bytes.size())),
        file_name_(file_name) {}

  absl::StatusOr<C3dFile> Read() {
    if (size_ < kBlockBytes) {
      return Error(0,
                   absl::StrFormat("only %d bytes: too short for a C3D header (512 bytes)", size_));
    }
    if (data_[1] != kKey) {
      return Error(
          1, absl::StrFormat("not a C3D file: header byte 2 is 0x%02x, expected 0x50", data_[1]));
    }
    if (absl::Status s = FindParameterSection(); !s.ok()) return s;
    ReadHeader();
    if (absl::Status s = ReadParameters(); !s.ok()) return s;
    if (absl::Status s = ApplyParameters(); !s.ok()) return s;
    if (absl::Status s = ReadData(); !s.ok()) return s;
    return std::move(file_);
  }

 private:
  bool Has(int64_t pos, int64_t n) const { return pos >= 0 && n >= 0 && pos <= size_ - n; }
  uint16_t Word(int word) const { return decoder_.U16(data_ + 2 * (word - 1)); }
  float HeaderFloat(int word) const { return decoder_.F32(data_ + 2 * (word - 1)); }

  absl::Status Error(int64_t offset, absl::string_view message) const {
    return absl::InvalidArgumentError(absl::StrCat(file_name_, ": byte ", offset, ": ", message));
  }
  absl::Status FieldError(absl::string_view message) const {
    return absl::InvalidArgumentError(absl::StrCat(file_name_, ": ", message));
  }
  void Warn(std::string message) { file_.warnings.push_back(std::move(message)); }

  // Where the parameter section is and the processor type it declares.
  absl::Status FindParameterSection() {
    const int block = data_[0];
    if (block == 0) {
      Warn("header byte 1 is 0: no parameter section");
      GuessProcessor();
      return absl::OkStatus();
    }
    if (block == 1) return Error(0, "the parameter section cannot start at block 1 (the header)");
    param_offset_ = (block - 1) * kBlockBytes;
    if (!Has(param_offset_, 4)) {
      return Error(0, absl::StrFormat("parameter section at block %d (byte %d) is past the end of "
                                      "the file (%d bytes)",
                                      block, param_offset_, size_));
    }
    const uint8_t* section = data_ + param_offset_;
    const int processor = section[3];
    if (processor >= 84 && processor <= 86) {
      file_.processor = static_cast<C3dProcessor>(processor);
      decoder_ = Decoder(file_.processor);
      param_blocks_ = section[2];
      has_section_ = true;
      return absl::OkStatus();
    }
    if (section[0] == 0 && section[1] == 0 && section[2] == 0 && processor == 0) {
      Warn(absl::StrFormat("the parameter section at block %d is empty", block));
      GuessProcessor();
      return absl::OkStatus();
    }
    return Error(
        param_offset_ + 3,
        absl::StrFormat("unknown processor type %d (84 Intel, 85 DEC, 86 MIPS)", processor));
  }

  // Without a parameter section: MIPS when only big-endian gives a data start
  // block inside the file, else Intel. DEC floats cannot be told from Intel.
  void GuessProcessor() {
    const int64_t blocks = size_ / kBlockBytes;
    auto plausible = [&](C3dProcessor p) {
      const int64_t start = Decoder(p).U16(data_ + 16);
      return start >= 2 && start <= blocks;
    };
    file_.processor = !plausible(C3dProcessor::kIntel) && plausible(C3dProcessor::kMips)
                          ? C3dProcessor::kMips
                          : C3dProcessor::kIntel;
    decoder_ = Decoder(file_.processor);
    Warn(absl::StrCat("processor type unknown: ", C3dProcessorName(file_.processor),
                      " byte order assumed"));
  }

  void ReadHeader() {
    header_.points = Word(2);
    header_.analog_values = Word(3);
    header_.first_frame = Word(4);
    header_.last_frame = Word(5);
    header_.scale = HeaderFloat(7);
    header_.data_start_block = Word(9);
    header_.analog_samples = Word(10);
    header_.rate_hz = HeaderFloat(11);
  }

  // The group and parameter records (c3d_parameters.cc).
  absl::Status ReadParameters() {
    if (!has_section_) return absl::OkStatus();
    // The records end where the data start (or at the end of the file).
    int64_t limit = size_;
    if (header_.data_start_block > 0) {
      const int64_t data_offset = (header_.data_start_block - 1) * kBlockBytes;
      if (data_offset <= param_offset_) {
        return Error(16, absl::StrFormat("data start block %d is not after the parameter section "
                                         "(block %d)",
                                         header_.data_start_block, data_[0]));
      }
      limit = std::min(limit, data_offset);
    }
    internal::ParameterChain chain = internal::ReadParameterChain(
        data_, param_offset_, limit, param_blocks_, decoder_, &file_.warnings);
    file_.parameters = std::move(chain.parameters);
    file_.has_parameters = chain.records > 0;
    return absl::OkStatus();
  }

  // The first value of GROUP:NAME as an unsigned count, if present.
  std::optional<double> Count(absl::string_view group, absl::string_view name) const {
    const C3dParameter* p = file_.FindParameter(group, name);
    if (p == nullptr || p->numbers.empty()) return std::nullopt;
    return p->UnsignedAt(0);
  }
  std::optional<double> Number(absl::string_view group, absl::string_view name) const {
    const C3dParameter* p = file_.FindParameter(group, name);
    if (p == nullptr || p->numbers.empty()) return std::nullopt;
    return p->numbers[0];
  }

  // NAME, NAME2, NAME3, ... of a group, concatenated (LABELS holds at most
  // 255 strings; writers continue in LABELS2 and so on).
  std::vector<std::string> Strings(absl::string_view group, absl::string_view name) const {
    std::vector<std::string> all;
    for (int i = 1;; ++i) {
      const C3dParameter* p =
          file_.FindParameter(group, i == 1 ? std::string(name) : absl::StrCat(name, i));
      if (p == nullptr) break;
      all.insert(all.end(), p->strings.begin(), p->strings.end());
    }
    return all;
  }

  // Cross-checks header and parameters; labels, units, frames, rate.
  absl::Status ApplyParameters() {
    const int points = header_.points;
    if (!file_.has_parameters) {
      Warn("no parameter section: labels unknown, units assumed mm");
    }
    if (std::optional<double> used = Count("POINT", "USED"); used && *used != points) {
      Warn(absl::StrFormat("POINT:USED is %g but the header says %d points; the header is used",
                           *used, points));
    }

    // Scale: the header's sign says int or float; its size scales ints.
    file_.point_scale = header_.scale;
    const std::optional<double> scale = Number("POINT", "SCALE");
    if (!std::isfinite(header_.scale)) {
      return Error(12, "header POINT:SCALE (words 7-8) is not a number");
    }
    if (scale && !Near(*scale, header_.scale)) {
      Warn(absl::StrFormat("POINT:SCALE is %g but the header says %g; the header is used", *scale,
                           header_.scale));
    }
    file_.float_data = header_.scale < 0;
    if (header_.scale == 0) {
      if (!scale || !std::isfinite(*scale) || *scale == 0) {
        return Error(12, "header POINT:SCALE is 0 and no usable POINT:SCALE parameter");
      }
      Warn(absl::StrFormat("header POINT:SCALE is 0; POINT:SCALE %g is used", *scale));
      file_.point_scale = *scale;
      file_.float_data = *scale < 0;
    }

    // Rate: the header's, unless it is unusable.
    file_.rate_hz = header_.rate_hz;
    const std::optional<double> rate = Number("POINT", "RATE");
    if (!(std::isfinite(header_.rate_hz) && header_.rate_hz > 0)) {
      if (!rate || !std::isfinite(*rate) || *rate <= 0) {
        return Error(20, absl::StrFormat("header frame rate (words 11-12) is %g and there is no "
                                         "usable POINT:RATE",
                                         header_.rate_hz));
      }
      Warn(absl::StrFormat("header frame rate is %g; POINT:RATE %g Hz is used", header_.rate_hz,
                           *rate));
      file_.rate_hz = *rate;
    } else if (rate && !Near(*rate, header_.rate_hz)) {
      Warn(absl::StrFormat("POINT:RATE is %g Hz but the header says %g Hz; the header is used",
                           *rate, header_.rate_hz));
    }

    if (std::optional<double> start = Count("POINT", "DATA_START"); start) {
      if (header_.data_start_block == 0 && *start > 0 && *start <= 65535) {
        Warn(absl::StrFormat("header data start block is 0; POINT:DATA_START %g is used", *start));
        header_.data_start_block = static_cast<int64_t>(*start);
      } else if (*start != header_.data_start_block) {
        Warn(
            absl::StrFormat("POINT:DATA_START is %g but the header says block %d; the header is "
                            "used",
                            *start, header_.data_start_block));
      }
    }

    // Frames: the header's words, or TRIAL's 32-bit fields for long files.
    int64_t first = header_.first_frame, last = header_.last_frame;
    const C3dParameter* trial_start = file_.FindParameter("TRIAL", "ACTUAL_START_FIELD");
    const C3dParameter* trial_end = file_.FindParameter("TRIAL", "ACTUAL_END_FIELD");
    if (trial_start != nullptr && trial_end != nullptr && trial_start->numbers.size() >= 2 &&
        trial_end->numbers.size() >= 2 && trial_start->type == 2 && trial_end->type == 2) {
      const int64_t start = static_cast<int64_t>(trial_start->UnsignedAt(0)) |
                            static_cast<int64_t>(trial_start->UnsignedAt(1)) << 16;
      const int64_t end = static_cast<int64_t>(trial_end->UnsignedAt(0)) |
                          static_cast<int64_t>(trial_end->UnsignedAt(1)) << 16;
      if (start != first || end != last) {
        if (last != 65535) {
          Warn(
              absl::StrFormat("TRIAL:ACTUAL_START_FIELD/END_FIELD say frames %d..%d, the header "
                              "%d..%d; TRIAL's are used",
                              start, end, first, last));
        }
        first = start;
        last = end;
      }
    }
    if (first == 0) {
      Warn("first frame is 0 (C3D frames count from 1): read as 1");
      first = 1;
      ++last;
    }
    if (last + 1 < first) {
      return FieldError(
          absl::StrFormat("header: last frame %d is before first frame %d", last, first));
    }
    file_.first_frame = first;
    file_.frames = last - first + 1;
    if (std::optional<double> frames = Count("POINT", "FRAMES");
        frames && *frames != file_.frames && !(*frames == 65535 && file_.frames > 65535)) {
      Warn(absl::StrFormat("POINT:FRAMES is %g but the header says %d frames; the header is used",
                           *frames, file_.frames));
    }

    // Units.
    const C3dParameter* units = file_.FindParameter("POINT", "UNITS");
    file_.units = units != nullptr && !units->strings.empty() ? units->strings[0] : "";
    const std::string unit = absl::AsciiStrToLower(file_.units);
    if (unit == "mm") {
      file_.metres_per_unit = 0.001;
    } else if (unit == "cm") {
      file_.metres_per_unit = 0.01;
    } else if (unit == "m") {
      file_.metres_per_unit = 1;
    } else if (unit.empty()) {
      file_.metres_per_unit = 0.001;
      if (file_.has_parameters) Warn("no POINT:UNITS: mm assumed");
    } else {
      return Error(units->file_offset,
                   absl::StrFormat("POINT:UNITS is '%s': not a length unit this reader knows (mm, "
                                   "cm, m)",
                                   file_.units));
    }

    // Labels and descriptions, one per point.
    std::vector<std::string> labels = Strings("POINT", "LABELS");
    std::vector<std::string> descriptions = Strings("POINT", "DESCRIPTIONS");
    file_.labels_from_file = !labels.empty() && points > 0;
    if (file_.has_parameters && points > 0 && static_cast<int64_t>(labels.size()) < points) {
      Warn(absl::StrFormat("POINT:LABELS names %d of the %d points; the others are unnamed",
                           labels.size(), points));
    }
    labels.resize(points);
    descriptions.resize(points);
    file_.labels = std::move(labels);
    file_.descriptions = std::move(descriptions);
    absl::flat_hash_map<absl::string_view, int> first_with_label;
    for (int i = 0; i < points; ++i) {
      if (file_.labels[i].empty()) continue;
      auto [it, inserted] = first_with_label.try_emplace(file_.labels[i], i);
      if (!inserted) {
        Warn(absl::StrFormat("points %d and %d have the same label '%s'", it->second + 1, i + 1,
                             file_.labels[i]));
      }
    }

    // Analog: only counted (their samples are skipped).
    file_.analog_values_per_frame = header_.analog_values;
    file_.analog_samples_per_frame = header_.analog_samples;
    const std::optional<double> analog_rate = Number("ANALOG", "RATE");
    if (header_.analog_values > 0) {
      if (header_.analog_samples == 0) {
        // Word 10 unset: ANALOG:RATE / POINT rate, when it divides the values.
        const double ratio = analog_rate ? std::round(*analog_rate / file_.rate_hz) : 0;
        file_.analog_samples_per_frame =
            ratio >= 1 && ratio <= header_.analog_values &&
                    header_.analog_values % static_cast<int>(ratio) == 0
                ? static_cast<int>(ratio)
                : 1;
      }
      file_.analog_channels = header_.analog_values / file_.analog_samples_per_frame;
      if (header_.analog_values % file_.analog_samples_per_frame != 0) {
        Warn(
            absl::StrFormat("%d analog values per frame are not a multiple of %d samples per "
                            "channel",
                            header_.analog_values, file_.analog_samples_per_frame));
      }
    }
    if (analog_rate && header_.analog_values > 0 &&
        !Near(*analog_rate / file_.rate_hz, file_.analog_samples_per_frame)) {
      Warn(
          absl::StrFormat("ANALOG:RATE %g Hz is not %d samples per %g Hz frame (header word "
                          "10); the header is used",
                          *analog_rate, file_.analog_samples_per_frame, file_.rate_hz));
    }
    if (std::optional<double> used = Count("ANALOG", "USED");
        used && *used != file_.analog_channels) {
      Warn(
          absl::StrFormat("ANALOG:USED is %g but the header implies %d analog channels (%d "
                          "values per frame); the header is used",
                          *used, file_.analog_channels, header_.analog_values));
    }
    return absl::OkStatus();
  }

  absl::Status ReadData() {
    if (header_.data_start_block < 2) {
      return Error(16, absl::StrFormat("data start block %d (header word 9) must be 2 or more",
                                       header_.data_start_block));
    }
    const int64_t data_offset = (header_.data_start_block - 1) * kBlockBytes;
    const int64_t points = header_.points;
    const int64_t word_bytes = file_.float_data ? 4 : 2;
    const int64_t frame_bytes = (points * 4 + header_.analog_values) * word_bytes;
    int64_t total = 0;
    if (!CheckedMul(file_.frames, frame_bytes, &total) || data_offset > size_ ||
        total > size_ - data_offset) {
      return Error(data_offset,
                   absl::StrFormat("the data section is truncated: %d frames of %d bytes (%d "
                                   "points, %d analog values, %s) need %s bytes from here, the "
                                   "file has %d",
                                   file_.frames, frame_bytes, points, header_.analog_values,
                                   file_.float_data ? "float" : "int16",
                                   total > 0 ? absl::StrCat(total) : "more than 2^63",
                                   std::max<int64_t>(0, size_ - data_offset)));
    }
    // Checked before allocating: 12 bytes of positions and 1 of validity per
    // point and frame against at least 8 input bytes.
    int64_t values = 0, decoded = 0;
    if (!CheckedMul(file_.frames, points, &values) || !CheckedMul(values, 13, &decoded) ||
        decoded > kMaxDecodedPerInputByte * size_ + kDecodedSlackBytes) {
      return FieldError(
          absl::StrFormat("%d frames x %d points would decode to more than %d times "
                          "the file's size",
                          file_.frames, points, kMaxDecodedPerInputByte));
    }
    file_.positions_m.assign(values * 3, 0.0f);
    file_.valid.assign(values, 0);
    const double scale = std::abs(file_.point_scale) * file_.metres_per_unit;
    int64_t not_finite = 0;
    for (int64_t f = 0; points > 0 && f < file_.frames; ++f) {
      const uint8_t* frame = data_ + data_offset + f * frame_bytes;
      for (int64_t p = 0; p < points; ++p) {
        const uint8_t* word = frame + p * 4 * word_bytes;
        double xyz[3];
        bool valid;
        if (file_.float_data) {
          for (int i = 0; i < 3; ++i) xyz[i] = decoder_.F32(word + 4 * i) * file_.metres_per_unit;
          valid = decoder_.F32(word + 12) >= 0;  // false for NaN too
        } else {
          for (int i = 0; i < 3; ++i) xyz[i] = decoder_.I16(word + 2 * i) * scale;
          valid = decoder_.I16(word + 6) >= 0;
        }
        // Not finite, or (a huge int scale) too large for a float metre value.
        auto representable = [](double v) { return std::abs(v) <= kMaxFloat; };
        if (valid && !(representable(xyz[0]) && representable(xyz[1]) && representable(xyz[2]))) {
          valid = false;
          ++not_finite;
        }
        if (!valid) continue;
        const int64_t index = f * points + p;
        file_.valid[index] = 1;
        for (int i = 0; i < 3; ++i) file_.positions_m[index * 3 + i] = static_cast<float>(xyz[i]);
      }
    }
    if (not_finite > 0) {
      Warn(absl::StrFormat("%d point positions were not finite float numbers: read as invalid",
                           not_finite));
    }
    return absl::OkStatus();
  }

  const uint8_t* data_;
  int64_t size_;
  std::string file_name_;
  Decoder decoder_{C3dProcessor::kIntel};
  bool has_section_ = false;
  int64_t param_offset_ = 0;
  int param_blocks_ = 0;
  Header header_;
  C3dFile file_;
};

}  // namespace

absl::string_view C3dProcessorName(C3dProcessor processor) {
  switch (processor) {
    case C3dProcessor::kIntel:
      return "Intel";
    case C3dProcessor::kDec:
      return "DEC";
    case C3dProcessor::kMips:
      return "MIPS";
  }
  return "unknown";
}

double C3dParameter::UnsignedAt(size_t i) const {
  CALIB_CHECK(i < numbers.size()) << name << ": index " << i << " of " << numbers.size();
  const double v = numbers[i];
  if (type == 2 && v < 0) return v + 65536;
  if (type == 1 && v < 0) return v + 256;
  return v;
}

const C3dParameter* C3dFile::FindParameter(absl::string_view group, absl::string_view name) const {
  for (const C3dParameter& p : parameters) {
    if (absl::EqualsIgnoreCase(p.group, group) && absl::EqualsIgnoreCase(p.name, name)) return &p;
  }
  return nullptr;
}

absl::StatusOr<C3dFile> ReadC3d(absl::string_view bytes, absl::string_view file_name) {
  return Reader(bytes, file_name).Read();
}

absl::StatusOr<C3dFile> ReadC3dFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open the file"));
  const std::streamoff size = in.tellg();
  if (size < 0) return absl::InvalidArgumentError(absl::StrCat(path, ": cannot read the file"));
  if (size > kMaxC3dFileBytes) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: %d bytes: larger than the %d bytes a C3D file is read up to", path,
                        static_cast<int64_t>(size), kMaxC3dFileBytes));
  }
  std::string bytes(static_cast<size_t>(size), '\0');
  in.seekg(0);
  if (!in.read(bytes.data(), size)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": read failed"));
  }
  return ReadC3d(bytes, path);
}

}  // namespace calib::io
