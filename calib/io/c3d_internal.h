// Internals of the C3D reader (c3d.cc, c3d_parameters.cc), not for use
// outside calib/io: numbers in a file's byte order and float format, and the
// parameter section's record chain.
#ifndef CALIB_IO_C3D_INTERNAL_H_
#define CALIB_IO_C3D_INTERNAL_H_

#include <bit>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "calib/check.h"
#include "calib/io/c3d.h"

namespace calib::io::internal {

inline constexpr int64_t kBlockBytes = 512;

inline bool CheckedMul(int64_t a, int64_t b, int64_t* out) {
  return !__builtin_mul_overflow(a, b, out);
}

// Numbers in the file's byte order and float format. Callers bounds-check.
class Decoder {
 public:
  explicit Decoder(C3dProcessor processor) : processor_(processor) {}

  uint16_t U16(const uint8_t* b) const {
    return processor_ == C3dProcessor::kMips ? static_cast<uint16_t>(b[0] << 8 | b[1])
                                             : static_cast<uint16_t>(b[1] << 8 | b[0]);
  }
  int16_t I16(const uint8_t* b) const { return static_cast<int16_t>(U16(b)); }

  float F32(const uint8_t* b) const {
    switch (processor_) {
      case C3dProcessor::kIntel:
        return std::bit_cast<float>(static_cast<uint32_t>(b[0] | b[1] << 8 | b[2] << 16) |
                                    static_cast<uint32_t>(b[3]) << 24);
      case C3dProcessor::kMips:
        return std::bit_cast<float>(static_cast<uint32_t>(b[3] | b[2] << 8 | b[1] << 16) |
                                    static_cast<uint32_t>(b[0]) << 24);
      case C3dProcessor::kDec:
        return DecFloat(b);
    }
    CALIB_CHECK(false) << "processor " << static_cast<int>(processor_);
    return 0;
  }

 private:
  // VAX F: the first 16-bit word holds sign, 8 exponent bits (bias 128) and
  // the high fraction bits, the second the low 16; value 0.1f * 2^(e-128),
  // i.e. 1.f * 2^(e-129). Exponent 0 is zero (or, with the sign, a reserved
  // operand, read as NaN so the point comes out invalid). Decoded exactly
  // rather than "swap and divide by 4", which rounds for tiny exponents.
  static float DecFloat(const uint8_t* b) {
    const uint32_t bits = static_cast<uint32_t>(b[1]) << 24 | static_cast<uint32_t>(b[0]) << 16 |
                          static_cast<uint32_t>(b[3]) << 8 | b[2];
    const int exponent = static_cast<int>(bits >> 23 & 0xff);
    const bool negative = (bits >> 31) != 0;
    if (exponent == 0) return negative ? std::nanf("") : 0.0f;
    const double fraction = 1.0 + static_cast<double>(bits & 0x7fffff) / (1 << 23);
    const double value = std::ldexp(fraction, exponent - 129);
    return static_cast<float>(negative ? -value : value);
  }

  C3dProcessor processor_;
};

// Trims the blanks and NULs that pad C3D strings, at both ends.
std::string TrimC3dString(absl::string_view text);

struct ParameterChain {
  // Resolved to their groups (C3dParameter::group), in file order.
  std::vector<C3dParameter> parameters;
  // Group and parameter records read.
  int records = 0;
};

// Follows the record chain of a parameter section from byte `start` of
// `data`; records must end before `limit` (the data start or the file end).
// `declared_blocks` is the section header's block count, `section_offset`
// where the section starts. Corruption ends the chain with a warning naming
// its byte offset (see c3d.h); the chain always advances, so this returns.
ParameterChain ReadParameterChain(const uint8_t* data, int64_t section_offset, int64_t limit,
                                  int declared_blocks, const Decoder& decoder,
                                  std::vector<std::string>* warnings);

}  // namespace calib::io::internal

#endif  // CALIB_IO_C3D_INTERNAL_H_
