#include "calib/io/c3d.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "calib/io/c3d_test_writer.h"

namespace calib::io {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using testing::TestC3dWriter;
using testing::TestPoint;

const char kSampleDir[] = "tests/data/c3d";
const char kCorpusDir[] = "calib/io/fuzz/c3d_corpus";

// Three points over four frames, the second point invalid in the second
// frame, values on the 0.1 mm grid so int and float files hold the same
// numbers.
TestC3dWriter ThreePoints() {
  TestC3dWriter w;
  w.labels = {"ff_tip", "  TH_TIP ", "wrist"};
  for (int f = 0; f < 4; ++f) {
    std::vector<TestPoint> frame;
    for (int p = 0; p < 3; ++p) {
      frame.push_back({100.5f * (p + 1) + f, -20.5f - p, 300.0f + 0.5f * f, 0});
    }
    if (f == 1) frame[1].residual = -1;
    w.frames.push_back(frame);
  }
  return w;
}

absl::StatusOr<C3dFile> Parse(const std::string& bytes) { return ReadC3d(bytes, "test.c3d"); }

std::string Warnings(const C3dFile& file) { return absl::StrJoin(file.warnings, "\n"); }

void ExpectThreePoints(const C3dFile& file, double metres_per_unit) {
  ASSERT_EQ(file.frames, 4);
  ASSERT_EQ(file.points(), 3);
  EXPECT_THAT(file.labels, ElementsAre("ff_tip", "TH_TIP", "wrist"));
  EXPECT_DOUBLE_EQ(file.rate_hz, 120);
  for (int f = 0; f < 4; ++f) {
    for (int p = 0; p < 3; ++p) {
      SCOPED_TRACE(absl::StrCat("frame ", f, " point ", p));
      const bool invalid = f == 1 && p == 1;
      ASSERT_EQ(file.Valid(f, p), !invalid);
      const float* xyz = file.Position(f, p);
      if (invalid) {
        EXPECT_THAT(std::vector<float>(xyz, xyz + 3), ElementsAre(0, 0, 0));
        continue;
      }
      EXPECT_NEAR(xyz[0], (100.5 * (p + 1) + f) * metres_per_unit, 1e-6);
      EXPECT_NEAR(xyz[1], (-20.5 - p) * metres_per_unit, 1e-6);
      EXPECT_NEAR(xyz[2], (300.0 + 0.5 * f) * metres_per_unit, 1e-6);
    }
  }
}

TEST(C3dTest, IntelIntegerWithAnalogSamples) {
  TestC3dWriter w = ThreePoints();
  w.analog_channels = 2;
  w.analog_samples = 3;
  w.first_frame = 11;
  absl::StatusOr<C3dFile> file = Parse(w.Build());
  ASSERT_TRUE(file.ok()) << file.status();
  ExpectThreePoints(*file, 0.001);
  EXPECT_EQ(file->first_frame, 11);
  EXPECT_FALSE(file->float_data);
  EXPECT_EQ(file->processor, C3dProcessor::kIntel);
  EXPECT_EQ(file->units, "mm");
  EXPECT_NEAR(file->point_scale, 0.1, 1e-7);
  EXPECT_EQ(file->analog_channels, 2);
  EXPECT_EQ(file->analog_samples_per_frame, 3);
  EXPECT_EQ(file->analog_values_per_frame, 6);
  EXPECT_TRUE(file->labels_from_file);
  EXPECT_TRUE(file->warnings.empty()) << Warnings(*file);
  // Locked names have a negative length; the flag survives.
  const C3dParameter* used = file->FindParameter("point", "used");
  ASSERT_NE(used, nullptr);
  EXPECT_TRUE(used->locked);
  EXPECT_EQ(used->group, "POINT");
  EXPECT_FALSE(file->FindParameter("POINT", "RATE")->locked);
}

// The same recording in every processor format and in int and float reads
// the same, and the float formats exactly the same.
TEST(C3dTest, EveryProcessorAndDataFormatReadsTheSame) {
  std::vector<C3dFile> floats;
  for (C3dProcessor processor : {C3dProcessor::kIntel, C3dProcessor::kDec, C3dProcessor::kMips}) {
    for (bool float_data : {false, true}) {
      SCOPED_TRACE(absl::StrCat(C3dProcessorName(processor), float_data ? " float" : " int"));
      TestC3dWriter w = ThreePoints();
      w.processor = processor;
      w.float_data = float_data;
      w.analog_channels = 1;
      absl::StatusOr<C3dFile> file = Parse(w.Build());
      ASSERT_TRUE(file.ok()) << file.status();
      EXPECT_EQ(file->processor, processor);
      EXPECT_EQ(file->float_data, float_data);
      EXPECT_TRUE(file->warnings.empty()) << Warnings(*file);
      ExpectThreePoints(*file, 0.001);
      if (float_data) floats.push_back(*std::move(file));
    }
  }
  ASSERT_EQ(floats.size(), 3u);
  EXPECT_EQ(floats[0].positions_m, floats[1].positions_m);
  EXPECT_EQ(floats[0].positions_m, floats[2].positions_m);
}

TEST(C3dTest, DecFloatsAreExactIncludingTinyAndHugeValues) {
  TestC3dWriter w;
  w.processor = C3dProcessor::kDec;
  w.float_data = true;
  w.units = "m";
  w.labels = {"a", "b"};
  w.frames = {{{1.5e-37f, -3.25f, 1.0e37f, 0}, {0.0f, -0.0f, 123456.789f, 2.0f}}};
  absl::StatusOr<C3dFile> file = Parse(w.Build());
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_THAT(std::vector<float>(file->positions_m),
              ElementsAre(1.5e-37f, -3.25f, 1.0e37f, 0.0f, 0.0f, 123456.789f));
  EXPECT_NEAR(file->rate_hz, 120, 0);
}

TEST(C3dTest, UnitsConvertToMetres) {
  for (const auto& [units, metres] : std::vector<std::pair<std::string, double>>{
           {"mm", 0.001}, {"MM", 0.001}, {"cm", 0.01}, {"m", 1}, {"m ", 1}}) {
    SCOPED_TRACE(units);
    TestC3dWriter w = ThreePoints();
    w.float_data = true;
    w.units = units;
    absl::StatusOr<C3dFile> file = Parse(w.Build());
    ASSERT_TRUE(file.ok()) << file.status();
    ExpectThreePoints(*file, metres);
    EXPECT_DOUBLE_EQ(file->metres_per_unit, metres);
  }
  TestC3dWriter w = ThreePoints();
  w.units = "in";
  absl::StatusOr<C3dFile> file = Parse(w.Build());
  ASSERT_FALSE(file.ok());
  EXPECT_EQ(file.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(file.status().message(), HasSubstr("POINT:UNITS is 'in'"));
  EXPECT_THAT(file.status().message(), HasSubstr("test.c3d: byte "));

  // No POINT:UNITS: mm, said.
  w.units = "";
  file = Parse(w.Build());
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_THAT(Warnings(*file), HasSubstr("no POINT:UNITS: mm assumed"));
  ExpectThreePoints(*file, 0.001);
}

TEST(C3dTest, WithoutParametersReadsFromTheHeader) {
  TestC3dWriter w = ThreePoints();
  w.float_data = true;
  w.with_parameters = false;
  absl::StatusOr<C3dFile> file = Parse(w.Build());
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_FALSE(file->has_parameters);
  EXPECT_FALSE(file->labels_from_file);
  EXPECT_THAT(file->labels, ElementsAre("", "", ""));
  EXPECT_THAT(Warnings(*file), HasSubstr("no parameter section: labels unknown, units assumed mm"));
  EXPECT_EQ(file->units, "");
  EXPECT_EQ(file->frames, 4);
  EXPECT_TRUE(file->Valid(0, 1));
  EXPECT_FALSE(file->Valid(1, 1));
  EXPECT_NEAR(file->Position(3, 2)[0], (301.5 + 3) * 0.001, 1e-6);
}

TEST(C3dTest, LongLabelListsContinueInLabels2) {
  TestC3dWriter w;
  w.float_data = true;
  for (int p = 0; p < 300; ++p) w.labels.push_back(absl::StrCat("m", p + 1));
  w.frames.assign(2, std::vector<TestPoint>(300, TestPoint{1, 2, 3, 0}));
  absl::StatusOr<C3dFile> file = Parse(w.Build());
  ASSERT_TRUE(file.ok()) << file.status();
  ASSERT_EQ(file->points(), 300);
  EXPECT_EQ(file->labels[0], "m1");
  EXPECT_EQ(file->labels[254], "m255");
  EXPECT_EQ(file->labels[255], "m256");
  EXPECT_EQ(file->labels[299], "m300");
  EXPECT_TRUE(file->warnings.empty()) << Warnings(*file);
}

TEST(C3dTest, ParametersKeepTypesAndDimensions) {
  TestC3dWriter w = ThreePoints();
  TestC3dWriter enc;  // for the encodings only
  std::string matrix;
  for (int i = 0; i < 6; ++i) matrix += enc.F32(0.5f * i);
  w.extras.push_back({"MATRIX", 4, {3, 2}, matrix});
  w.extras.push_back({"BYTES", 1, {3}, std::string("\x01\xff\x7f", 3), true});
  w.extras.push_back({"WORDS", 2, {2}, enc.U16(-2) + enc.U16(40000)});
  w.extras.push_back({"NAMES", -1, {3, 2}, "ab c  "});
  absl::StatusOr<C3dFile> file = Parse(w.Build());
  ASSERT_TRUE(file.ok()) << file.status();
  const C3dParameter* m = file->FindParameter("POINT", "MATRIX");
  ASSERT_NE(m, nullptr);
  EXPECT_THAT(m->dimensions, ElementsAre(3, 2));
  EXPECT_THAT(m->numbers, ElementsAre(0, 0.5, 1, 1.5, 2, 2.5));
  const C3dParameter* b = file->FindParameter("POINT", "BYTES");
  EXPECT_THAT(b->numbers, ElementsAre(1, -1, 127));
  EXPECT_TRUE(b->locked);
  EXPECT_EQ(b->UnsignedAt(1), 255);
  const C3dParameter* words = file->FindParameter("POINT", "WORDS");
  EXPECT_THAT(words->numbers, ElementsAre(-2, 40000 - 65536));
  EXPECT_EQ(words->UnsignedAt(1), 40000);
  EXPECT_THAT(file->FindParameter("POINT", "NAMES")->strings, ElementsAre("ab", "c"));
}

// Files past 65535 frames keep the frame range in TRIAL's 32-bit fields
// (two int16 words, low word first) and 65535 in the header.
TEST(C3dTest, TrialFieldsGiveTheFrameRange) {
  TestC3dWriter w = ThreePoints();
  TestC3dWriter enc;
  w.extras.push_back(
      {"ACTUAL_START_FIELD", 2, {2}, enc.U16(70000 - 65536) + enc.U16(1), false, "TRIAL"});
  w.extras.push_back(
      {"ACTUAL_END_FIELD", 2, {2}, enc.U16(70003 - 65536) + enc.U16(1), false, "TRIAL"});
  std::string bytes = w.Build();
  bytes.replace(6, 4, enc.U16(65535) + enc.U16(65535));
  absl::StatusOr<C3dFile> file = Parse(bytes);
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_EQ(file->first_frame, 70000);
  ExpectThreePoints(*file, 0.001);
  // POINT:FRAMES (4) matches; nothing to say.
  EXPECT_TRUE(file->warnings.empty()) << Warnings(*file);

  // A header that disagrees with TRIAL (without the 65535 marker) is told.
  bytes.replace(6, 4, enc.U16(1) + enc.U16(4));
  file = Parse(bytes);
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_EQ(file->first_frame, 70000);
  EXPECT_THAT(Warnings(*file), HasSubstr("TRIAL:ACTUAL_START_FIELD/END_FIELD say frames "
                                         "70000..70003, the header 1..4; TRIAL's are used"));
}

TEST(C3dTest, HeaderAndParametersThatDisagreeWarnAndTheHeaderWins) {
  TestC3dWriter w = ThreePoints();
  std::string bytes = w.Build();
  // POINT:RATE 100 Hz against the header's 120.
  const int64_t rate = w.record_offset["POINT:RATE"] + 2 + 4 + 2 + 2;
  bytes.replace(rate, 4, w.F32(100));
  absl::StatusOr<C3dFile> file = Parse(bytes);
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_DOUBLE_EQ(file->rate_hz, 120);
  EXPECT_THAT(Warnings(*file), HasSubstr("POINT:RATE is 100 Hz but the header says 120 Hz"));

  // A header without a rate uses POINT:RATE.
  bytes.replace(20, 4, w.F32(0));
  file = Parse(bytes);
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_DOUBLE_EQ(file->rate_hz, 100);
  // Neither: an error naming the header words.
  bytes.replace(rate, 4, w.F32(-1));
  file = Parse(bytes);
  ASSERT_FALSE(file.ok());
  EXPECT_THAT(file.status().message(), HasSubstr("frame rate (words 11-12)"));
}

TEST(C3dTest, CorruptRecordStopsTheParametersAndNamesItsOffset) {
  TestC3dWriter w = ThreePoints();
  std::string bytes = w.Build();
  // POINT:FRAMES gets an offset of -1, like bad_parameter_section.c3d.
  const int64_t at = w.record_offset["POINT:FRAMES"];
  bytes.replace(at + 2 + 6, 2, w.U16(-1));
  absl::StatusOr<C3dFile> file = Parse(bytes);
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_THAT(Warnings(*file), HasSubstr(absl::StrCat("byte ", at,
                                                      ": corrupt parameter record: "
                                                      "parameter FRAMES: offset to the next")));
  EXPECT_THAT(Warnings(*file), HasSubstr("5 records before it kept"));
  // Records after it (UNITS, LABELS) are lost; the data still read.
  EXPECT_EQ(file->FindParameter("POINT", "UNITS"), nullptr);
  EXPECT_NE(file->FindParameter("POINT", "DATA_START"), nullptr);
  EXPECT_FALSE(file->labels_from_file);
  EXPECT_EQ(file->frames, 4);
  EXPECT_TRUE(file->Valid(0, 0));
}

TEST(C3dTest, OffsetPastTheSectionStopsThere) {
  TestC3dWriter w = ThreePoints();
  std::string bytes = w.Build();
  const int64_t at = w.record_offset["POINT:LABELS"];
  bytes.replace(at + 2 + 6, 2, w.U16(0x7fff));
  absl::StatusOr<C3dFile> file = Parse(bytes);
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_THAT(Warnings(*file), HasSubstr(absl::StrCat("byte ", at,
                                                      ": parameter LABELS: offset to "
                                                      "the next record points to byte")));
  // LABELS itself was whole, so the labels are there.
  EXPECT_THAT(file->labels, ElementsAre("ff_tip", "TH_TIP", "wrist"));
}

TEST(C3dTest, BadHeadersAreErrorsNamingTheByte) {
  const std::string good = ThreePoints().Build();
  struct Case {
    int64_t at;
    std::string bytes;
    std::string message;
  };
  TestC3dWriter enc;
  for (const Case& c : std::vector<Case>{
           {1, "\x51", "byte 1: not a C3D file: header byte 2 is 0x51, expected 0x50"},
           {0, "\x01", "byte 0: the parameter section cannot start at block 1"},
           {0, "\xf0", "is past the end of the file"},
           {515, "\x57", "byte 515: unknown processor type 87"},
           {16, enc.U16(1), "byte 16: data start block 1 is not after the parameter section"},
           {16, enc.U16(200), "the data section is truncated"},
       }) {
    std::string bytes = good;
    bytes.replace(c.at, c.bytes.size(), c.bytes);
    absl::StatusOr<C3dFile> file = Parse(bytes);
    ASSERT_FALSE(file.ok()) << c.message;
    EXPECT_EQ(file.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(file.status().message(), HasSubstr(c.message));
    EXPECT_THAT(file.status().message(), HasSubstr("test.c3d: "));
  }
  // Last frame before first frame.
  std::string bytes = good;
  bytes.replace(6, 2, enc.U16(9));
  absl::StatusOr<C3dFile> file = Parse(bytes);
  ASSERT_FALSE(file.ok());
  EXPECT_THAT(file.status().message(), HasSubstr("last frame 4 is before first frame 9"));
  EXPECT_FALSE(Parse(good.substr(0, 511)).ok());
  EXPECT_THAT(Parse("").status().message(), HasSubstr("too short for a C3D header"));
}

TEST(C3dTest, TruncatedFilesFailAtEveryLengthAndNeverCrash) {
  TestC3dWriter w = ThreePoints();
  const std::string good = w.Build();
  const int64_t data_end = w.data_offset + 4 * 3 * 8;
  for (int64_t n = 0; n < data_end; ++n) {
    absl::StatusOr<C3dFile> file = Parse(good.substr(0, n));
    // Cutting off data is an error; a cut in the parameter section can only
    // lose records, and then the data are not there either.
    ASSERT_FALSE(file.ok()) << "length " << n;
  }
  absl::StatusOr<C3dFile> file = Parse(good.substr(0, data_end - 1));
  EXPECT_THAT(file.status().message(), HasSubstr("the data section is truncated: 4 frames of 24 "
                                                 "bytes (3 points, 0 analog values, int16) need "
                                                 "96 bytes from here, the file has 95"));
  EXPECT_TRUE(Parse(good.substr(0, data_end)).ok());
}

// Every byte of a small file set to a few values: always returns, and an OK
// result is self-consistent.
TEST(C3dTest, SingleByteCorruptionsNeverCrash) {
  TestC3dWriter w = ThreePoints();
  w.analog_channels = 1;
  const std::string good = w.Build();
  int ok = 0;
  for (size_t i = 0; i < good.size(); ++i) {
    for (char value : {'\x00', '\x01', '\x7f', '\x80', '\xff'}) {
      std::string bytes = good;
      bytes[i] = value;
      absl::StatusOr<C3dFile> file = Parse(bytes);
      if (!file.ok()) continue;
      ++ok;
      ASSERT_EQ(file->positions_m.size(), static_cast<size_t>(file->frames * file->points() * 3));
      ASSERT_EQ(file->valid.size(), static_cast<size_t>(file->frames * file->points()));
      for (float v : file->positions_m) ASSERT_TRUE(std::isfinite(v)) << "byte " << i;
    }
  }
  EXPECT_GT(ok, 0);
}

TEST(C3dTest, HostileCountsFailWithoutAllocating) {
  TestC3dWriter enc;
  std::string bytes = ThreePoints().Build();
  // 65535 points x 65535 frames in a 2.5 KB file.
  bytes.replace(2, 2, enc.U16(65535));
  bytes.replace(8, 2, enc.U16(65535));
  absl::StatusOr<C3dFile> file = Parse(bytes);
  ASSERT_FALSE(file.ok());
  EXPECT_THAT(file.status().message(), HasSubstr("truncated"));

  // A parameter whose dimensions claim 255^7 elements.
  TestC3dWriter w = ThreePoints();
  w.extras.push_back({"HUGE", 4, {255, 255, 255, 255, 255, 255, 255}, ""});
  file = Parse(w.Build());
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_THAT(Warnings(*file), HasSubstr("parameter HUGE: its 280440836828437500 data bytes run "
                                         "past the parameter section"));
  // A char parameter of length-0 strings decodes to nothing.
  TestC3dWriter z = ThreePoints();
  z.extras.push_back({"EMPTY", -1, {0, 255, 255, 255, 255, 255, 255}, ""});
  file = Parse(z.Build());
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_TRUE(file->FindParameter("POINT", "EMPTY")->strings.empty());
}

// Found by the fuzzer: an int file whose scale makes positions overflow a
// float. They read as invalid, with a warning, never as infinities.
TEST(C3dTest, PositionsBeyondFloatRangeAreInvalid) {
  TestC3dWriter w = ThreePoints();
  w.units = "m";
  std::string bytes = w.Build();
  bytes.replace(12, 4, w.F32(3e38f));
  absl::StatusOr<C3dFile> file = Parse(bytes);
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_THAT(Warnings(*file), HasSubstr("11 point positions were not finite float numbers"));
  for (uint8_t v : file->valid) EXPECT_EQ(v, 0);
  for (float v : file->positions_m) EXPECT_EQ(v, 0.0f);
}

TEST(C3dTest, MissingFileIsNotFound) {
  absl::StatusOr<C3dFile> file = ReadC3dFile("/nonexistent/x.c3d");
  EXPECT_EQ(file.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(file.status().message(), HasSubstr("/nonexistent/x.c3d"));
}

// --- The sample files in tests/data/c3d -----------------------------------

// The files are part of the repository, so a missing one fails the test
// (NOT_FOUND naming the path) instead of skipping it.
absl::StatusOr<C3dFile> Sample(const std::string& name) {
  return ReadC3dFile(std::string(kSampleDir) + "/" + name);
}

void Describe(const std::string& name, const C3dFile& file) {
  std::cout << name << ": " << C3dProcessorName(file.processor) << " "
            << (file.float_data ? "float" : "int") << ", " << file.frames << " frames from "
            << file.first_frame << " at " << file.rate_hz << " Hz, " << file.points() << " points ("
            << absl::StrJoin(file.labels, " ") << "), units '" << file.units << "', "
            << file.analog_channels << " analog channels\n";
  for (const std::string& w : file.warnings) std::cout << "  warning: " << w << "\n";
}

// Variants of one recording: `a` float, `b` float (exact) or int. An int
// file holds the real values quantised to |scale| steps; rounding keeps them
// within half a step, which Eb015pi does. pc_int.c3d, though, truncated:
// 59 of its coordinates sit one whole step below sgi_real's value (e.g.
// 2043 steps for 574.7357 mm = 2043.9999 steps), so `max_steps` says how many
// steps are allowed and `max_over_half` how many coordinates may exceed half
// a step.
void ExpectSameRecording(const C3dFile& a, const C3dFile& b, double max_steps = 0.5,
                         int64_t max_over_half = 0) {
  ASSERT_EQ(a.frames, b.frames);
  ASSERT_EQ(a.points(), b.points());
  EXPECT_EQ(a.labels, b.labels);
  EXPECT_EQ(a.rate_hz, b.rate_hz);
  EXPECT_EQ(a.first_frame, b.first_frame);
  EXPECT_EQ(a.valid, b.valid);
  if (b.float_data) {
    EXPECT_EQ(a.positions_m, b.positions_m);
    return;
  }
  // In the file's units; 1e-3 of a step covers float rounding of the metres.
  const double step = std::abs(b.point_scale);
  double worst = 0;
  int64_t over_half = 0;
  for (size_t i = 0; i < a.positions_m.size(); ++i) {
    const double d = std::abs(a.positions_m[i] - b.positions_m[i]) / a.metres_per_unit;
    worst = std::max(worst, d);
    if (d > step * (0.5 + 1e-3)) ++over_half;
  }
  std::cout << "int vs real: worst difference " << worst << " " << a.units << " = " << worst / step
            << " steps of " << step << "; " << over_half << " of " << a.positions_m.size()
            << " coordinates beyond half a step\n";
  EXPECT_LE(worst, step * (max_steps + 1e-3));
  EXPECT_LE(over_half, max_over_half);
}

TEST(C3dSampleTest, Eb015VariantsReadAlike) {
  absl::StatusOr<C3dFile> pi = Sample("Eb015pi.c3d"), pr = Sample("Eb015pr.c3d"),
                          vr = Sample("Eb015vr.c3d");
  ASSERT_TRUE(pi.ok()) << pi.status();
  ASSERT_TRUE(pr.ok()) << pr.status();
  ASSERT_TRUE(vr.ok()) << vr.status();
  Describe("Eb015pi", *pi);
  Describe("Eb015pr", *pr);
  Describe("Eb015vr", *vr);
  EXPECT_EQ(pr->processor, C3dProcessor::kIntel);
  EXPECT_EQ(vr->processor, C3dProcessor::kDec);
  EXPECT_FALSE(pi->float_data);
  EXPECT_TRUE(pr->float_data && vr->float_data);
  EXPECT_EQ(pr->frames, 450);
  EXPECT_EQ(pr->points(), 26);
  EXPECT_DOUBLE_EQ(pr->rate_hz, 50);
  EXPECT_EQ(pr->labels[0], "RFT1");
  EXPECT_EQ(pr->labels[25], "pv4");
  EXPECT_EQ(pr->units, "mm");
  EXPECT_EQ(pr->analog_channels, 16);
  EXPECT_EQ(pr->analog_samples_per_frame, 4);
  EXPECT_TRUE(pr->warnings.empty()) << Warnings(*pr);
  // Frame 1, RFT1, from the bytes: (248.583, 226.833, 37.417) mm.
  EXPECT_NEAR(pr->Position(0, 0)[0], 0.248583, 1e-6);
  EXPECT_NEAR(pr->Position(0, 0)[2], 0.037417, 1e-6);
  ExpectSameRecording(*pr, *vr);
  ExpectSameRecording(*pr, *pi);
}

TEST(C3dSampleTest, Sample01VariantsReadAlike) {
  absl::StatusOr<C3dFile> pc = Sample("pc_int.c3d"), dec = Sample("Dec_real.c3d"),
                          sgi = Sample("sgi_real.c3d");
  ASSERT_TRUE(pc.ok()) << pc.status();
  ASSERT_TRUE(dec.ok()) << dec.status();
  ASSERT_TRUE(sgi.ok()) << sgi.status();
  Describe("pc_int", *pc);
  Describe("Dec_real", *dec);
  Describe("sgi_real", *sgi);
  EXPECT_EQ(sgi->processor, C3dProcessor::kMips);
  EXPECT_EQ(dec->processor, C3dProcessor::kDec);
  EXPECT_EQ(sgi->frames, 89);
  EXPECT_EQ(sgi->points(), 36);
  EXPECT_DOUBLE_EQ(sgi->rate_hz, 50);
  EXPECT_EQ(sgi->labels[0], "RFT1");
  // sgi_real's last record (POINT:LABELS) has its offset in Intel byte
  // order: it points into the data, so the chain stops there, labels kept.
  EXPECT_THAT(Warnings(*sgi), HasSubstr("parameter LABELS: offset to the next record points"));
  ExpectSameRecording(*sgi, *dec);
  ExpectSameRecording(*sgi, *pc, /*max_steps=*/1, /*max_over_half=*/59);
}

TEST(C3dSampleTest, PhaseSpaceFileWithoutParameters) {
  absl::StatusOr<C3dFile> file = Sample("phasespace_sample.c3d");
  ASSERT_TRUE(file.ok()) << file.status();
  Describe("phasespace_sample", *file);
  EXPECT_FALSE(file->has_parameters);
  EXPECT_FALSE(file->labels_from_file);
  EXPECT_EQ(file->points(), 40);
  EXPECT_EQ(file->frames, 701);
  EXPECT_DOUBLE_EQ(file->rate_hz, 30);
  EXPECT_TRUE(file->float_data);
  EXPECT_EQ(file->processor, C3dProcessor::kIntel);
  EXPECT_DOUBLE_EQ(file->metres_per_unit, 0.001);
  EXPECT_THAT(Warnings(*file), HasSubstr("no parameter section: labels unknown, units assumed mm"));
  // From the bytes: 1281 of the 28040 point-frames have residual -1.
  int64_t valid = 0;
  for (uint8_t v : file->valid) valid += v;
  EXPECT_EQ(valid, 28040 - 1281);
  EXPECT_NEAR(file->Position(0, 0)[2], 1.29668, 1e-5);
}

TEST(C3dSampleTest, BadParameterSectionRecovers) {
  absl::StatusOr<C3dFile> file = Sample("bad_parameter_section.c3d");
  ASSERT_TRUE(file.ok()) << file.status();
  Describe("bad_parameter_section", *file);
  // The section declares 12 blocks from block 2, but the data start at block
  // 12 (byte 5632; the frames fill the file exactly from there). EVENT:LABELS
  // at byte 5564 runs into the data, and the "empty" group the readme
  // describes (name length 9, offset -1, at byte 5771) is data bytes: the
  // chain stops at EVENT:LABELS, keeping the 39 records before it.
  EXPECT_THAT(Warnings(*file),
              HasSubstr("byte 5564: corrupt parameter record: parameter LABELS: its 192 data "
                        "bytes run past the parameter section (which ends at byte 5632); stopped "
                        "reading parameters there (39 records before it kept)"));
  EXPECT_EQ(file->points(), 45);
  EXPECT_EQ(file->labels[0], "P1");
  EXPECT_EQ(file->labels[44], "P45");
  EXPECT_EQ(file->frames, 332);
  EXPECT_DOUBLE_EQ(file->rate_hz, 120);
  EXPECT_EQ(file->units, "mm");
  EXPECT_EQ(file->analog_channels, 32);
  EXPECT_EQ(file->analog_samples_per_frame, 10);
  // The data read consistently: every valid position is within 5 m and
  // markers move smoothly, typically < 1 cm per frame at 120 Hz (walking;
  // the fastest, a foot in swing, 5.3 cm). Misaligned frames would jump.
  int64_t valid = 0;
  double worst_step_m = 0;
  std::vector<double> steps_m;
  for (int64_t f = 0; f < file->frames; ++f) {
    for (int64_t p = 0; p < file->points(); ++p) {
      if (!file->Valid(f, p)) continue;
      ++valid;
      for (int i = 0; i < 3; ++i) ASSERT_LT(std::abs(file->Position(f, p)[i]), 5.0);
      if (f > 0 && file->Valid(f - 1, p)) {
        double step_m = 0;
        for (int i = 0; i < 3; ++i) {
          step_m = std::max<double>(
              step_m, std::abs(file->Position(f, p)[i] - file->Position(f - 1, p)[i]));
        }
        steps_m.push_back(step_m);
        worst_step_m = std::max(worst_step_m, step_m);
      }
    }
  }
  ASSERT_FALSE(steps_m.empty());
  std::sort(steps_m.begin(), steps_m.end());
  const double median_step_m = steps_m[steps_m.size() / 2];
  std::cout << valid << " valid point-frames; step per frame: median " << median_step_m
            << " m, largest " << worst_step_m << " m\n";
  EXPECT_GT(valid, file->frames * file->points() / 2);
  EXPECT_LT(median_step_m, 0.01);
  EXPECT_LT(worst_step_m, 0.06);
}

// --- The fuzzer's corpus, replayed -----------------------------------------

TEST(C3dCorpusTest, EveryCorpusFileReturns) {
  ASSERT_TRUE(std::filesystem::exists(kCorpusDir)) << kCorpusDir << " is missing from the tree";
  int files = 0, ok = 0;
  for (const auto& entry : std::filesystem::directory_iterator(kCorpusDir)) {
    if (!entry.is_regular_file()) continue;
    std::ifstream in(entry.path(), std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), {});
    absl::StatusOr<C3dFile> file = ReadC3d(bytes, entry.path().filename().string());
    ++files;
    if (!file.ok()) continue;
    ++ok;
    ASSERT_EQ(file->positions_m.size(), static_cast<size_t>(file->frames * file->points() * 3));
    ASSERT_EQ(file->valid.size(), static_cast<size_t>(file->frames * file->points()));
    for (float v : file->positions_m) ASSERT_TRUE(std::isfinite(v)) << entry.path();
  }
  std::cout << files << " corpus files, " << ok << " read OK\n";
  EXPECT_GT(files, 0);
}

}  // namespace
}  // namespace calib::io
