// The parameter section's record chain (declared in c3d_internal.h).
#include <algorithm>
#include <cstdlib>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/io/c3d_internal.h"

namespace calib::io::internal {
namespace {

// A real file has a few hundred records; more means a chain gone wrong.
constexpr int kMaxParameterRecords = 1 << 16;

class ChainReader {
 public:
  ChainReader(const uint8_t* data, int64_t section_offset, int64_t limit, int declared_blocks,
              const Decoder& decoder, std::vector<std::string>* warnings)
      : data_(data),
        section_offset_(section_offset),
        limit_(limit),
        declared_blocks_(declared_blocks),
        decoder_(decoder),
        warnings_(warnings) {}

  ParameterChain Read() {
    const int64_t declared_end = section_offset_ + declared_blocks_ * kBlockBytes;
    std::vector<std::pair<int, std::string>> groups;  // group id (> 0), name
    std::vector<std::pair<int, C3dParameter>> parameters;
    bool warned_declared = false;
    int64_t pos = section_offset_ + 4;
    for (;;) {
      if (pos + 2 > limit_) {
        if (records_ > 0) {
          Warn(absl::StrFormat("byte %d: the parameter records end without an end record", pos));
        }
        break;
      }
      const int name_length = static_cast<int8_t>(data_[pos]);
      const int id = static_cast<int8_t>(data_[pos + 1]);
      if (name_length == 0) break;  // the end record
      if (id == 0) {
        Corrupt(pos, "group id 0");
        break;
      }
      const int length = std::abs(name_length);
      const int64_t offset_pos = pos + 2 + length;
      if (offset_pos + 2 > limit_) {
        Corrupt(pos, "the record runs past the parameter section");
        break;
      }
      const std::string name(reinterpret_cast<const char*>(data_ + pos + 2), length);
      bool printable = true;
      for (char c : name) printable = printable && c > 0x20 && c < 0x7f;
      if (!printable) {
        Corrupt(pos, "its name is not printable text");
        break;
      }
      const int offset = decoder_.I16(data_ + offset_pos);
      const bool last = offset == 0;
      const int64_t next = offset_pos + offset;
      const std::string what = absl::StrCat(id < 0 ? "group " : "parameter ", name);

      int64_t end = offset_pos + 2;  // where the record's fixed part ends
      C3dParameter parameter;
      if (id > 0) {
        if (end + 2 > limit_) {
          Corrupt(pos, absl::StrCat(what, ": the record runs past the parameter section"));
          break;
        }
        parameter.type = static_cast<int8_t>(data_[end]);
        const int dimensions = data_[end + 1];
        if (parameter.type != -1 && parameter.type != 1 && parameter.type != 2 &&
            parameter.type != 4) {
          Corrupt(pos, absl::StrCat(what, ": unknown data type ", parameter.type));
          break;
        }
        if (dimensions > 7) {
          Corrupt(pos, absl::StrCat(what, ": ", dimensions, " dimensions (at most 7)"));
          break;
        }
        end += 2;
        if (end + dimensions > limit_) {
          Corrupt(pos, absl::StrCat(what, ": the record runs past the parameter section"));
          break;
        }
        int64_t count = 1;
        for (int d = 0; d < dimensions; ++d) {
          parameter.dimensions.push_back(data_[end + d]);
          CALIB_CHECK(CheckedMul(count, data_[end + d], &count)) << "255^7 fits in 64 bits";
        }
        end += dimensions;
        const int64_t data_bytes = count * std::abs(parameter.type);
        if (data_bytes > limit_ - end) {
          Corrupt(pos, absl::StrFormat("%s: its %d data bytes run past the parameter section "
                                       "(which ends at byte %d)",
                                       what, data_bytes, limit_));
          break;
        }
        DecodeParameterData(data_ + end, count, &parameter);
        end += data_bytes;
      }
      if (!last && next < end) {
        Corrupt(pos, absl::StrFormat("%s: offset to the next record %d points back into the "
                                     "record (to byte %d)",
                                     what, offset, next));
        break;
      }
      // The description, when its length byte and text lie within the record
      // (and the section: `next` is checked against the limit only below).
      const int64_t record_end = last ? limit_ : std::min(next, limit_);
      if (end < record_end && data_[end] <= record_end - end - 1) {
        parameter.description = TrimC3dString(
            absl::string_view(reinterpret_cast<const char*>(data_ + end + 1), data_[end]));
      }
      parameter.name = name;
      parameter.locked = name_length < 0;
      parameter.file_offset = pos;
      if (id < 0) {
        groups.emplace_back(-id, name);
      } else {
        parameters.emplace_back(id, std::move(parameter));
      }
      ++records_;
      if (last) break;
      if (next >= limit_) {
        Warn(
            absl::StrFormat("byte %d: %s: offset to the next record points to byte %d, past the "
                            "parameter section (which ends at byte %d); stopped reading "
                            "parameters there",
                            pos, what, next, limit_));
        break;
      }
      if (next > declared_end && !warned_declared) {
        Warn(
            absl::StrFormat("parameter records run past the %d blocks the parameter section "
                            "declares",
                            declared_blocks_));
        warned_declared = true;
      }
      if (records_ >= kMaxParameterRecords) {
        Warn(absl::StrFormat("more than %d parameter records: stopped reading there",
                             kMaxParameterRecords));
        break;
      }
      pos = next;
    }

    int orphans = 0;
    ParameterChain chain;
    for (auto& [group_id, parameter] : parameters) {
      for (const auto& [id, name] : groups) {
        if (id == group_id) {
          parameter.group = name;
          break;
        }
      }
      if (parameter.group.empty()) ++orphans;
      chain.parameters.push_back(std::move(parameter));
    }
    if (orphans > 0) Warn(absl::StrCat(orphans, " parameters have no group record"));
    chain.records = records_;
    return chain;
  }

 private:
  void Warn(std::string message) { warnings_->push_back(std::move(message)); }

  void Corrupt(int64_t pos, absl::string_view problem) {
    Warn(
        absl::StrFormat("byte %d: corrupt parameter record: %s; stopped reading parameters there "
                        "(%d records before it kept)",
                        pos, problem, records_));
  }

  // Reads the char/byte/int16/float data of a parameter record.
  void DecodeParameterData(const uint8_t* p, int64_t count, C3dParameter* parameter) {
    if (parameter->type == -1) {
      const int64_t length = parameter->dimensions.empty() ? count : parameter->dimensions[0];
      if (length == 0) return;  // no data, whatever the other dimensions say
      for (int64_t i = 0; i < count; i += length) {
        parameter->strings.push_back(
            TrimC3dString(absl::string_view(reinterpret_cast<const char*>(p + i), length)));
      }
      return;
    }
    parameter->numbers.reserve(count);
    for (int64_t i = 0; i < count; ++i) {
      switch (parameter->type) {
        case 1:
          parameter->numbers.push_back(static_cast<int8_t>(p[i]));
          break;
        case 2:
          parameter->numbers.push_back(decoder_.I16(p + 2 * i));
          break;
        default:
          parameter->numbers.push_back(decoder_.F32(p + 4 * i));
          break;
      }
    }
  }

  const uint8_t* data_;
  int64_t section_offset_;
  int64_t limit_;
  int declared_blocks_;
  const Decoder& decoder_;
  std::vector<std::string>* warnings_;
  int records_ = 0;
};

}  // namespace

std::string TrimC3dString(absl::string_view text) {
  while (!text.empty() && (text.back() == '\0' || absl::ascii_isspace(text.back()))) {
    text.remove_suffix(1);
  }
  return std::string(absl::StripLeadingAsciiWhitespace(text));
}

ParameterChain ReadParameterChain(const uint8_t* data, int64_t section_offset, int64_t limit,
                                  int declared_blocks, const Decoder& decoder,
                                  std::vector<std::string>* warnings) {
  return ChainReader(data, section_offset, limit, declared_blocks, decoder, warnings).Read();
}

}  // namespace calib::io::internal
