#include "formats/csv.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

namespace calib::formats {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

// Asserts `result` failed with INVALID_ARGUMENT and exactly `message`.
template <typename T>
void ExpectError(const absl::StatusOr<T>& result, const std::string& message) {
  ASSERT_FALSE(result.ok()) << "parsed, expected: " << message;
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(result.status().message(), message);
}

TEST(MocapCsvTest, ParsesMillimetresIntoMetres) {
  absl::StatusOr<MocapTable> table = ParseMocapCsv(
      "timestamp_s,ff_tip.x,ff_tip.y,ff_tip.z,12.x,12.y,12.z\n"
      "0.5,1000,-2000,250.5,1,2,3\n",
      "mocap.csv", LengthUnit::kMillimetre);
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_THAT(table->marker_ids, ElementsAre("ff_tip", "12"));
  EXPECT_THAT(table->timestamps_s, ElementsAre(0.5));
  EXPECT_THAT(table->positions_m, ElementsAre(1.0f, -2.0f, 0.2505f, 0.001f, 0.002f, 0.003f));
  EXPECT_THAT(table->visible, ElementsAre(1, 1));
}

TEST(MocapCsvTest, ParsesMetres) {
  absl::StatusOr<MocapTable> table =
      ParseMocapCsv("timestamp_s,a.x,a.y,a.z\n1,0.25,-1e-3,+2\n", "m.csv", LengthUnit::kMetre);
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_THAT(table->positions_m, ElementsAre(0.25f, -0.001f, 2.0f));
}

TEST(MocapCsvTest, SplitsMarkerIdAtLastDot) {
  absl::StatusOr<MocapTable> table = ParseMocapCsv(
      "timestamp_s,hand.ff.3.x,hand.ff.3.y,hand.ff.3.z\n0,1,2,3\n", "m.csv", LengthUnit::kMetre);
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_THAT(table->marker_ids, ElementsAre("hand.ff.3"));
}

TEST(MocapCsvTest, SkipsCommentsBlankLinesAndCarriageReturns) {
  absl::StatusOr<MocapTable> table = ParseMocapCsv(
      "# exported by test\r\n"
      "\r\n"
      "timestamp_s, a.x, a.y, a.z\r\n"
      "  # a comment between rows\n"
      "0, 1, 2, 3\r\n"
      "\n"
      "0.1,4,5,6",  // No final newline.
      "m.csv", LengthUnit::kMetre);
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_THAT(table->timestamps_s, ElementsAre(0.0, 0.1));
  EXPECT_THAT(table->positions_m, ElementsAre(1, 2, 3, 4, 5, 6));
}

TEST(MocapCsvTest, EmptyOrNanCellsMeanInvisible) {
  absl::StatusOr<MocapTable> table = ParseMocapCsv(
      "timestamp_s,a.x,a.y,a.z,b.x,b.y,b.z\n"
      "0,,,,1,2,3\n"
      "1,nan,NaN,NAN,4,5,6\n"
      "2,1,1,1,nan,,\n",
      "m.csv", LengthUnit::kMetre);
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_THAT(table->visible, ElementsAre(0, 1, 0, 1, 1, 0));
  // Invisible positions are stored as 0, as the proto asks.
  EXPECT_THAT(table->positions_m,
              ElementsAre(0, 0, 0, 1, 2, 3, 0, 0, 0, 4, 5, 6, 1, 1, 1, 0, 0, 0));
}

TEST(MocapCsvTest, HeaderOnlyIsAnEmptyTable) {
  absl::StatusOr<MocapTable> table =
      ParseMocapCsv("timestamp_s,a.x,a.y,a.z\n", "m.csv", LengthUnit::kMetre);
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_EQ(table->frames(), 0);
  EXPECT_EQ(table->markers(), 1);
}

TEST(MocapCsvTest, TimestampOnlyHeaderHasNoMarkers) {
  absl::StatusOr<MocapTable> table =
      ParseMocapCsv("timestamp_s\n0\n1\n", "m.csv", LengthUnit::kMetre);
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_EQ(table->frames(), 2);
  EXPECT_EQ(table->markers(), 0);
}

TEST(MocapCsvTest, Errors) {
  auto parse = [](const std::string& text) {
    return ParseMocapCsv(text, "mocap.csv", LengthUnit::kMillimetre);
  };
  const std::string header = "timestamp_s,ff_ext.x,ff_ext.y,ff_ext.z\n";
  ExpectError(parse(""),
              "mocap.csv: no header line (expected "
              "'timestamp_s,<marker>.x,<marker>.y,<marker>.z,...')");
  ExpectError(parse("# only a comment\n"),
              "mocap.csv: no header line (expected "
              "'timestamp_s,<marker>.x,<marker>.y,<marker>.z,...')");
  ExpectError(parse("time,a.x,a.y,a.z\n"),
              "mocap.csv:1: header: first column must be 'timestamp_s', found 'time' (expected "
              "'timestamp_s,<marker>.x,<marker>.y,<marker>.z,...')");
  ExpectError(parse("timestamp_s,a.y,a.x,a.z\n"),
              "mocap.csv:1: header: column 2 'a.y': expected '<marker>.x' "
              "(timestamp_s,<marker>.x,<marker>.y,<marker>.z,...)");
  ExpectError(parse("timestamp_s,a.x,b.y,a.z\n"),
              "mocap.csv:1: header: column 3 'b.y': expected 'a.y'");
  ExpectError(parse("timestamp_s,a.x,a.y\n"),
              "mocap.csv:1: header: ends after column 3: expected 'a.z'");
  ExpectError(parse("timestamp_s,.x,.y,.z\n"), "mocap.csv:1: header: column 2: empty marker id");
  ExpectError(parse("timestamp_s,a.x,a.y,a.z,a.x,a.y,a.z\n"),
              "mocap.csv:1: header: column 'a.x' appears twice (columns 2 and 5)");
  ExpectError(parse("timestamp_s,a.x,,a.z\n"), "mocap.csv:1: header: column 3 has no name");
  ExpectError(parse(header + "0,1,2\n"), "mocap.csv:2: expected 4 cells like the header, found 3");
  ExpectError(parse(header + "0,1,2,3,4\n"),
              "mocap.csv:2: expected 4 cells like the header, found 5");
  // Line numbers count comments and blank lines.
  ExpectError(parse("# c\n" + header + "\n# c\n0,1,abc,3\n"),
              "mocap.csv:5: column 'ff_ext.y': not a number: 'abc'");
  ExpectError(parse(header + "0,1,2,3x\n"), "mocap.csv:2: column 'ff_ext.z': not a number: '3x'");
  ExpectError(parse(header + "0,1,inf,3\n"), "mocap.csv:2: column 'ff_ext.y': not finite: 'inf'");
  ExpectError(parse(header + "0,1,,3\n"),
              "mocap.csv:2: marker 'ff_ext': x, y, z must be all numbers or all empty/nan "
              "('1', '', '3')");
  ExpectError(parse(header + "0,nan,2,3\n"),
              "mocap.csv:2: marker 'ff_ext': x, y, z must be all numbers or all empty/nan "
              "('nan', '2', '3')");
  ExpectError(parse(header + ",1,2,3\n"), "mocap.csv:2: column 'timestamp_s': empty cell: ''");
  ExpectError(parse(header + "t,1,2,3\n"), "mocap.csv:2: column 'timestamp_s': not a number: 't'");
  ExpectError(parse(header + "nan,1,2,3\n"),
              "mocap.csv:2: column 'timestamp_s': not finite: 'nan'");
  ExpectError(parse(header + "1,1,2,3\n0.5,1,2,3\n"),
              "mocap.csv:3: column 'timestamp_s': 0.5 is before the previous row's 1 "
              "(timestamps must not decrease)");
  // Long cells are shortened in messages.
  ExpectError(parse(header + "0,1," + std::string(50, 'z') + ",3\n"),
              "mocap.csv:2: column 'ff_ext.y': not a number: '" + std::string(40, 'z') + "...'");
}

TEST(MocapCsvTest, EqualTimestampsAreAllowed) {
  EXPECT_TRUE(ParseMocapCsv("timestamp_s\n1\n1\n", "m.csv", LengthUnit::kMetre).ok());
}

TEST(SensorCsvTest, Parses) {
  absl::StatusOr<SensorTable> table =
      ParseSensorCsv("# sensors\ntimestamp_s,FFJ3,THJ4\n0,2048,17.5\n0.001,1e3,0\n", "sensors.csv");
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_THAT(table->joints, ElementsAre("FFJ3", "THJ4"));
  EXPECT_THAT(table->timestamps_s, ElementsAre(0.0, 0.001));
  EXPECT_THAT(table->raw, ElementsAre(2048, 17.5, 1000, 0));
}

TEST(SensorCsvTest, Errors) {
  auto parse = [](const std::string& text) { return ParseSensorCsv(text, "sensors.csv"); };
  const std::string header = "timestamp_s,FFJ3,THJ4\n";
  ExpectError(parse(""),
              "sensors.csv: no header line (expected 'timestamp_s,<joint>,<joint>,...')");
  ExpectError(parse("t,FFJ3\n"),
              "sensors.csv:1: header: first column must be 'timestamp_s', found 't' (expected "
              "'timestamp_s,<joint>,<joint>,...')");
  ExpectError(parse("timestamp_s,FFJ3,FFJ3\n"),
              "sensors.csv:1: header: column 'FFJ3' appears twice (columns 2 and 3)");
  ExpectError(parse(header + "0,1\n"), "sensors.csv:2: expected 3 cells like the header, found 2");
  ExpectError(parse(header + "0,1,\n"), "sensors.csv:2: column 'THJ4': empty cell: ''");
  ExpectError(parse(header + "0,x1,2\n"), "sensors.csv:2: column 'FFJ3': not a number: 'x1'");
  ExpectError(parse(header + "0,nan,2\n"), "sensors.csv:2: column 'FFJ3': not finite: 'nan'");
  ExpectError(parse(header + "2,1,2\n1,1,2\n"),
              "sensors.csv:3: column 'timestamp_s': 1 is before the previous row's 2 "
              "(timestamps must not decrease)");
}

TEST(LengthUnitTest, Parses) {
  EXPECT_EQ(*ParseLengthUnit("mm"), LengthUnit::kMillimetre);
  EXPECT_EQ(*ParseLengthUnit("m"), LengthUnit::kMetre);
  EXPECT_FALSE(ParseLengthUnit("cm").ok());
}

MocapTable SampleMocap() {
  MocapTable table;
  table.marker_ids = {"ff_tip", "12", "th.a"};
  for (int frame = 0; frame < 200; ++frame) {
    table.timestamps_s.push_back(frame / 240.0);
    for (int marker = 0; marker < 3; ++marker) {
      bool visible = (frame + marker) % 7 != 0;
      table.visible.push_back(visible);
      for (int axis = 0; axis < 3; ++axis) {
        // Awkward floats: thirds, tiny and large values.
        float value =
            visible ? static_cast<float>((frame - 100) / 3.0 * (axis + 1) / 1000.0 + marker * 1e-7)
                    : 0.0f;
        table.positions_m.push_back(value);
      }
    }
  }
  return table;
}

void ExpectSameMocap(const MocapTable& a, const MocapTable& b) {
  EXPECT_EQ(a.marker_ids, b.marker_ids);
  EXPECT_EQ(a.timestamps_s, b.timestamps_s);
  EXPECT_EQ(a.positions_m, b.positions_m);
  EXPECT_EQ(a.visible, b.visible);
}

TEST(MocapCsvTest, RoundTripsExactlyInBothUnits) {
  const MocapTable table = SampleMocap();
  for (LengthUnit unit : {LengthUnit::kMillimetre, LengthUnit::kMetre}) {
    std::string text = FormatMocapCsv(table, unit);
    absl::StatusOr<MocapTable> back = ParseMocapCsv(text, "m.csv", unit);
    ASSERT_TRUE(back.ok()) << back.status();
    ExpectSameMocap(table, *back);
  }
}

TEST(MocapCsvTest, FormatsReadably) {
  MocapTable table;
  table.marker_ids = {"a", "b"};
  table.timestamps_s = {0.25};
  table.positions_m = {0.0125f, -0.5f, 1.0f, 0, 0, 0};
  table.visible = {1, 0};
  EXPECT_EQ(FormatMocapCsv(table, LengthUnit::kMillimetre),
            "timestamp_s,a.x,a.y,a.z,b.x,b.y,b.z\n0.25,12.5,-500,1000,,,\n");
}

TEST(MocapCsvTest, WritesShortestDigitsThatReadBack) {
  MocapTable table;
  table.marker_ids = {"a"};
  table.timestamps_s = {0};
  table.positions_m = {0.084147f, -0.0000125f, 123.25f};
  table.visible = {1};
  EXPECT_EQ(FormatMocapCsv(table, LengthUnit::kMillimetre),
            "timestamp_s,a.x,a.y,a.z\n0,84.147,-0.0125,123250\n");
  EXPECT_EQ(FormatMocapCsv(table, LengthUnit::kMetre),
            "timestamp_s,a.x,a.y,a.z\n0,0.084147,-0.0000125,123.25\n");
  table.positions_m = {1e-30f, 3e25f, 0.0f};
  EXPECT_EQ(FormatMocapCsv(table, LengthUnit::kMetre), "timestamp_s,a.x,a.y,a.z\n0,1e-30,3e25,0\n");
}

TEST(MocapCsvTest, RandomFloatsRoundTripExactly) {
  // Deterministic pseudo-random floats over many magnitudes (xorshift).
  MocapTable table;
  table.marker_ids = {"a"};
  uint32_t state = 12345;
  for (int frame = 0; frame < 20000; ++frame) {
    table.timestamps_s.push_back(frame);
    table.visible.push_back(1);
    for (int axis = 0; axis < 3; ++axis) {
      state ^= state << 13;
      state ^= state >> 17;
      state ^= state << 5;
      const double mantissa = (state % 2000001) / 1000.0 - 1000.0;  // -1000..1000
      table.positions_m.push_back(static_cast<float>(mantissa * std::pow(10.0, axis * 2 - 4)));
    }
  }
  for (LengthUnit unit : {LengthUnit::kMillimetre, LengthUnit::kMetre}) {
    absl::StatusOr<MocapTable> back = ParseMocapCsv(FormatMocapCsv(table, unit), "m.csv", unit);
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->positions_m, table.positions_m);
  }
}

TEST(SensorCsvTest, RoundTripsExactly) {
  SensorTable table;
  table.joints = {"FFJ3", "THJ4"};
  for (int sample = 0; sample < 100; ++sample) {
    table.timestamps_s.push_back(sample * 0.001);
    table.raw.push_back(static_cast<float>(sample * 41));
    table.raw.push_back(static_cast<float>(sample / 7.0));
  }
  absl::StatusOr<SensorTable> back = ParseSensorCsv(FormatSensorCsv(table), "s.csv");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->joints, table.joints);
  EXPECT_EQ(back->timestamps_s, table.timestamps_s);
  EXPECT_EQ(back->raw, table.raw);
}

TEST(SensorCsvTest, WritesNanAsEmptyCell) {
  SensorTable table;
  table.joints = {"A", "B"};
  table.timestamps_s = {1};
  table.raw = {std::nanf(""), 2};
  EXPECT_EQ(FormatSensorCsv(table), "timestamp_s,A,B\n1,,2\n");
}

TEST(CsvFileTest, WritesAndReadsFiles) {
  const std::string path = ::testing::TempDir() + "/csv_test_mocap.csv";
  const MocapTable table = SampleMocap();
  ASSERT_TRUE(WriteMocapCsv(table, LengthUnit::kMillimetre, path).ok());
  absl::StatusOr<MocapTable> back = ReadMocapCsv(path, LengthUnit::kMillimetre);
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameMocap(table, *back);
  std::remove(path.c_str());
}

TEST(CsvFileTest, MissingFileIsNotFound) {
  absl::StatusOr<SensorTable> table = ReadSensorCsv("/nonexistent/sensors.csv");
  ASSERT_FALSE(table.ok());
  EXPECT_EQ(table.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(table.status().message()), HasSubstr("/nonexistent/sensors.csv"));
}

}  // namespace
}  // namespace calib::formats
