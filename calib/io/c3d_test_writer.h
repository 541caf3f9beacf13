// Test support for the C3D reader: a tiny C3D writer (header, a parameter
// section with the POINT group and, when asked, ANALOG and TRIAL; point data
// and analog filler) in any processor format, int or float. It records where
// each parameter record starts, so tests can corrupt the bytes it built.
//
// Example:
//   TestC3dWriter w;
//   w.labels = {"a", "b"};
//   w.frames = {{{1, 2, 3, 0}, {4, 5, 6, -1}}};  // one frame; b invalid
//   std::string bytes = w.Build();
//   bytes.replace(w.record_offset["POINT:RATE"] + 10, 4, w.F32(100));
#ifndef CALIB_IO_C3D_TEST_WRITER_H_
#define CALIB_IO_C3D_TEST_WRITER_H_

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "calib/io/c3d.h"

namespace calib::io::testing {

struct TestPoint {
  float x = 0, y = 0, z = 0;
  float residual = 0;  // < 0: invalid
};

class TestC3dWriter {
 public:
  C3dProcessor processor = C3dProcessor::kIntel;
  bool float_data = false;
  float scale = 0.1f;  // |POINT:SCALE|; the sign is set from float_data
  float rate_hz = 120;
  int first_frame = 1;
  int analog_channels = 0;
  int analog_samples = 1;
  std::string units = "mm";
  std::vector<std::string> labels;
  // [frame][point], in `units` (ints are written as round(value / scale)).
  std::vector<std::vector<TestPoint>> frames;
  bool with_parameters = true;
  // Extra records appended to the POINT group: name -> (type, dims, raw data).
  struct Extra {
    std::string name;
    int type;
    std::vector<int> dims;
    std::string data;
    bool locked = false;
    std::string group = "POINT";  // or "TRIAL"
  };
  std::vector<Extra> extras;

  // Byte offset of each record ("POINT", "POINT:LABELS", ...), after Build().
  std::map<std::string, int64_t> record_offset;
  int64_t data_offset = 0;

  std::string U16(int v) const {
    const uint16_t u = static_cast<uint16_t>(v);
    std::string s(2, '\0');
    s[0] = static_cast<char>(processor == C3dProcessor::kMips ? u >> 8 : u & 0xff);
    s[1] = static_cast<char>(processor == C3dProcessor::kMips ? u & 0xff : u >> 8);
    return s;
  }
  std::string F32(float v) const {
    uint32_t bits = std::bit_cast<uint32_t>(v);
    if (processor == C3dProcessor::kDec) {
      // VAX F: 4 times the IEEE value, 16-bit halves swapped.
      const uint32_t b = v == 0 ? 0 : std::bit_cast<uint32_t>(v * 4);
      bits = (b >> 16) | (b << 16);
    }
    std::string s(4, '\0');
    for (int i = 0; i < 4; ++i) {
      const int shift = processor == C3dProcessor::kMips ? 24 - 8 * i : 8 * i;
      s[i] = static_cast<char>(bits >> shift & 0xff);
    }
    return s;
  }

  std::string Build() {
    const int points = static_cast<int>(labels.size());
    const int analog_values = analog_channels * analog_samples;
    // Parameters first, to know the data start block.
    std::string records;
    auto add = [&](const std::string& key, int name_length, int id, const std::string& name,
                   const std::string& body) {
      record_offset[key] = 512 + 4 + static_cast<int64_t>(records.size());
      records += static_cast<char>(name_length);
      records += static_cast<char>(id);
      records += name;
      records += U16(static_cast<int>(body.size()) + 2);
      records += body;
    };
    auto param = [&](const std::string& group, int id, const std::string& name, int type,
                     std::vector<int> dims, const std::string& data, bool locked = false) {
      std::string body;
      body += static_cast<char>(type);
      body += static_cast<char>(dims.size());
      for (int d : dims) body += static_cast<char>(d);
      body += data;
      body += '\0';  // no description
      const int n = static_cast<int>(name.size());
      add(group + ":" + name, locked ? -n : n, id, name, body);
    };
    auto chars = [](const std::vector<std::string>& strings, int length) {
      std::string s;
      for (const std::string& t : strings) s += t + std::string(length - t.size(), ' ');
      return s;
    };
    const int data_start_guess = 4;  // header, 2 parameter blocks
    if (with_parameters) {
      add("POINT", 5, -1, "POINT", std::string(1, '\0'));
      param("POINT", 1, "USED", 2, {}, U16(points), true);
      param("POINT", 1, "SCALE", 4, {}, F32(float_data ? -scale : scale));
      param("POINT", 1, "RATE", 4, {}, F32(rate_hz));
      param("POINT", 1, "DATA_START", 2, {}, U16(data_start_guess));
      param("POINT", 1, "FRAMES", 2, {}, U16(static_cast<int>(frames.size())));
      if (!units.empty()) param("POINT", 1, "UNITS", -1, {static_cast<int>(units.size())}, units);
      int length = 1;
      for (const std::string& l : labels) length = std::max<int>(length, l.size());
      if (!labels.empty()) {
        // At most 255 labels per record: the rest go to LABELS2, LABELS3, ...
        for (int start = 0, k = 1; start < points; start += 255, ++k) {
          const int n = std::min(255, points - start);
          std::vector<std::string> part(labels.begin() + start, labels.begin() + start + n);
          param("POINT", 1, k == 1 ? "LABELS" : absl::StrCat("LABELS", k), -1, {length, n},
                chars(part, length));
        }
      }
      bool trial = false;
      for (const Extra& e : extras) {
        if (e.group == "POINT") param("POINT", 1, e.name, e.type, e.dims, e.data, e.locked);
        trial = trial || e.group == "TRIAL";
      }
      if (trial) {
        add("TRIAL", 5, -3, "TRIAL", std::string(1, '\0'));
        for (const Extra& e : extras) {
          if (e.group == "TRIAL") param("TRIAL", 3, e.name, e.type, e.dims, e.data, e.locked);
        }
      }
      if (analog_channels > 0) {
        add("ANALOG", 6, -2, "ANALOG", std::string(1, '\0'));
        param("ANALOG", 2, "USED", 2, {}, U16(analog_channels));
        param("ANALOG", 2, "RATE", 4, {}, F32(rate_hz * analog_samples));
      }
      records += std::string(2, '\0');  // the end record
    }
    const int param_blocks = static_cast<int>((4 + records.size() + 511) / 512);
    const int data_start = 2 + std::max(param_blocks, 1);
    if (with_parameters) {
      // Patch POINT:DATA_START when the guess was wrong.
      const int64_t at = record_offset["POINT:DATA_START"] - 516 + 2 + 10 + 2 + 2;
      records.replace(at, 2, U16(data_start));
    }

    std::string header(512, '\0');
    header[0] = 2;
    header[1] = 0x50;
    auto put = [&](int word, const std::string& bytes) {
      header.replace(2 * (word - 1), bytes.size(), bytes);
    };
    put(2, U16(points));
    put(3, U16(analog_values));
    put(4, U16(first_frame));
    put(5, U16(first_frame + static_cast<int>(frames.size()) - 1));
    put(6, U16(10));
    put(7, F32(float_data ? -scale : scale));
    put(9, U16(data_start));
    put(10, U16(analog_samples));
    put(11, F32(rate_hz));

    std::string section(static_cast<size_t>(param_blocks) * 512, '\0');
    if (section.empty()) section.assign(512, '\0');
    section[0] = 1;
    section[1] = 0x50;
    section[2] = static_cast<char>(with_parameters ? param_blocks : 0);
    section[3] = static_cast<char>(static_cast<int>(processor));
    section.replace(4, records.size(), records);

    std::string data;
    for (const std::vector<TestPoint>& frame : frames) {
      for (const TestPoint& p : frame) {
        if (float_data) {
          data += F32(p.x) + F32(p.y) + F32(p.z) + F32(p.residual);
        } else {
          data += U16(std::lround(p.x / scale)) + U16(std::lround(p.y / scale)) +
                  U16(std::lround(p.z / scale)) + U16(p.residual < 0 ? -1 : 0);
        }
      }
      // Analog filler that would read as an invalid point if not skipped.
      for (int a = 0; a < analog_values; ++a) data += float_data ? F32(-1) : U16(-1);
    }
    data_offset = static_cast<int64_t>(data_start - 1) * 512;
    std::string file = header + section;
    file.resize(data_offset, '\0');
    file += data;
    file.resize((file.size() + 511) / 512 * 512, '\0');
    return file;
  }
};

}  // namespace calib::io::testing

#endif  // CALIB_IO_C3D_TEST_WRITER_H_
