#include "formats/c3d_mocap.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "absl/strings/str_cat.h"

namespace calib::formats {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

// A file of `labels.size()` points over 3 frames from frame 11 at 120 Hz:
// coordinate i of point p in frame f is 0.001 (p + 1) + 0.1 f + 0.01 i metres;
// point 1 is invalid in frame 2.
io::C3dFile MakeFile(std::vector<std::string> labels, bool labelled = true) {
  io::C3dFile file;
  file.labels = std::move(labels);
  file.labels_from_file = labelled;
  file.frames = 3;
  file.first_frame = 11;
  file.rate_hz = 120;
  for (int64_t f = 0; f < file.frames; ++f) {
    for (int64_t p = 0; p < file.points(); ++p) {
      const bool valid = !(f == 2 && p == 1);
      file.valid.push_back(valid ? 1 : 0);
      for (int i = 0; i < 3; ++i) {
        file.positions_m.push_back(valid ? 0.001f * (p + 1) + 0.1f * f + 0.01f * i : 0.0f);
      }
    }
  }
  return file;
}

TEST(C3dMocapTest, LabelThenIndexThenId) {
  const io::C3dFile file = MakeFile({"RFT1", "rft2", " THUMB ", "spare"});
  absl::StatusOr<C3dMocap> mocap =
      MapC3dToMarkers(file, {{"ff_tip", "RFT2", 0}, {"th", "", 1}, {"THUMB", "", 0}}, "walk.c3d");
  ASSERT_TRUE(mocap.ok()) << mocap.status();
  const MocapTable& table = mocap->table;
  EXPECT_THAT(table.marker_ids, ElementsAre("ff_tip", "th", "THUMB"));
  ASSERT_EQ(mocap->matches.size(), 3u);
  // RFT2 matches "rft2" ignoring case (no exact match).
  EXPECT_EQ(mocap->matches[0].point, 1);
  EXPECT_TRUE(mocap->matches[0].ignoring_case);
  EXPECT_EQ(mocap->matches[0].by, C3dMarkerMatch::By::kLabel);
  EXPECT_EQ(mocap->matches[1].point, 0);
  EXPECT_EQ(mocap->matches[1].by, C3dMarkerMatch::By::kIndex);
  // The label is trimmed before comparing.
  EXPECT_EQ(mocap->matches[2].point, 2);
  EXPECT_EQ(mocap->matches[2].by, C3dMarkerMatch::By::kId);
  EXPECT_FALSE(mocap->matches[2].ignoring_case);
  EXPECT_EQ(mocap->unmapped_points, 1);
  EXPECT_TRUE(mocap->missing.empty());

  // Frame i at (first_frame - 1 + i) / rate.
  EXPECT_THAT(table.timestamps_s, ElementsAre(10.0 / 120, 11.0 / 120, 12.0 / 120));
  ASSERT_EQ(table.positions_m.size(), 3u * 3 * 3);
  // Frame 0, marker ff_tip = point 1.
  EXPECT_THAT(std::vector<float>(table.positions_m.begin(), table.positions_m.begin() + 3),
              ElementsAre(file.Position(0, 1)[0], file.Position(0, 1)[1], file.Position(0, 1)[2]));
  // Point 1 is invalid in frame 2: ff_tip not visible there, at 0.
  EXPECT_THAT(table.visible, ElementsAre(1, 1, 1, 1, 1, 1, 0, 1, 1));
  EXPECT_EQ(table.positions_m[2 * 9 + 0], 0.0f);
}

TEST(C3dMocapTest, ExactMatchWinsOverCaseInsensitive) {
  const io::C3dFile file = MakeFile({"tip", "TIP"});
  absl::StatusOr<C3dMocap> mocap = MapC3dToMarkers(file, {{"m", "TIP", 0}}, "f.c3d");
  ASSERT_TRUE(mocap.ok()) << mocap.status();
  EXPECT_EQ(mocap->matches[0].point, 1);
  EXPECT_FALSE(mocap->matches[0].ignoring_case);
  // "Tip" matches both ignoring case: not unique, so missing.
  mocap = MapC3dToMarkers(file, {{"m", "Tip", 0}}, "f.c3d");
  ASSERT_FALSE(mocap.ok());
  EXPECT_THAT(mocap.status().message(),
              HasSubstr("m (mocap_label 'Tip': no exact match and 2 points match ignoring case)"));
}

TEST(C3dMocapTest, MissingMarkersAreListedOrLeftOut) {
  const io::C3dFile file = MakeFile({"A", "B"});
  const std::vector<C3dMarkerSource> markers = {
      {"a", "A", 0}, {"x", "NOPE", 0}, {"y", "", 7}, {"z", "", 0}};
  absl::StatusOr<C3dMocap> mocap = MapC3dToMarkers(file, markers, "walk.c3d");
  ASSERT_FALSE(mocap.ok());
  EXPECT_EQ(mocap.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(mocap.status().message(),
            "walk.c3d: no point for 3 of the robot's 4 markers: x (mocap_label 'NOPE': no point "
            "has this label), y (mocap_index 7: the file has 2 points), z (id 'z': no point has "
            "this label); the file's points: 1 A, 2 B");

  mocap = MapC3dToMarkers(file, markers, "walk.c3d", {.allow_missing_markers = true});
  ASSERT_TRUE(mocap.ok()) << mocap.status();
  EXPECT_THAT(mocap->table.marker_ids, ElementsAre("a"));
  EXPECT_EQ(mocap->missing.size(), 3u);
  EXPECT_EQ(mocap->unmapped_points, 1);

  // Not one marker: an error even when missing ones are allowed.
  mocap = MapC3dToMarkers(file, {{"x", "NOPE", 0}}, "walk.c3d", {.allow_missing_markers = true});
  ASSERT_FALSE(mocap.ok());
  EXPECT_THAT(mocap.status().message(), HasSubstr("none of the robot's 1 markers"));
}

TEST(C3dMocapTest, ConflictsAreErrors) {
  const io::C3dFile file = MakeFile({"A", "B", "A"});
  // Two points with the same exact label.
  absl::StatusOr<C3dMocap> mocap = MapC3dToMarkers(file, {{"m", "A", 0}}, "f.c3d");
  ASSERT_FALSE(mocap.ok());
  EXPECT_THAT(mocap.status().message(),
              HasSubstr("marker 'm': label 'A' is ambiguous: points 1 and 3 both have it"));
  // Two markers on one point.
  mocap = MapC3dToMarkers(file, {{"m", "B", 0}, {"n", "", 2}}, "f.c3d");
  ASSERT_FALSE(mocap.ok());
  EXPECT_THAT(mocap.status().message(), HasSubstr("markers 'm' and 'n' both map to point 2 'B'"));
  mocap = MapC3dToMarkers(file, {{"m", "", -1}}, "f.c3d");
  EXPECT_THAT(mocap.status().message(), HasSubstr("mocap_index -1"));
  mocap = MapC3dToMarkers(file, {}, "f.c3d");
  EXPECT_THAT(mocap.status().message(), HasSubstr("lists no markers"));
}

TEST(C3dMocapTest, UnlabelledFilesMapByIndexOnly) {
  const io::C3dFile file = MakeFile({"", "", ""}, /*labelled=*/false);
  absl::StatusOr<C3dMocap> mocap = MapC3dToMarkers(file, {{"12", "", 3}}, "ps.c3d");
  ASSERT_TRUE(mocap.ok()) << mocap.status();
  EXPECT_EQ(mocap->matches[0].point, 2);
  EXPECT_EQ(mocap->matches[0].label, "");
  // A marker id never matches an unnamed point, even one that looks like a number.
  mocap = MapC3dToMarkers(file, {{"1", "", 0}}, "ps.c3d");
  ASSERT_FALSE(mocap.ok());
  EXPECT_THAT(mocap.status().message(),
              HasSubstr("1 (id '1': the file has no point labels); the file's points: 1, 2, 3"));
}

TEST(C3dMocapTest, MarkerSourcesFromTheConfig) {
  calib::v1::RobotConfig config;
  calib::v1::Marker* a = config.add_markers();
  a->set_id("ff_tip");
  a->set_mocap_label("RFT1");
  calib::v1::Marker* b = config.add_markers();
  b->set_id("th_tip");
  b->set_mocap_index(4);
  config.add_markers()->set_id("wrist");
  const std::vector<C3dMarkerSource> sources = MarkerSources(config);
  ASSERT_EQ(sources.size(), 3u);
  EXPECT_EQ(sources[0].mocap_label, "RFT1");
  EXPECT_EQ(sources[1].mocap_index, 4);
  EXPECT_EQ(sources[2].id, "wrist");
  EXPECT_EQ(C3dMatchByName(C3dMarkerMatch::By::kIndex), "mocap_index");
}

// The real sample: labels RFT1.. and the lower-case "pv4".
TEST(C3dMocapTest, SampleFile) {
  const std::string path = "tests/data/c3d/Eb015pr.c3d";  // a missing file fails below
  absl::StatusOr<io::C3dFile> file = io::ReadC3dFile(path);
  ASSERT_TRUE(file.ok()) << file.status();
  absl::StatusOr<C3dMocap> mocap =
      MapC3dToMarkers(*file, {{"a", "RFT1", 0}, {"b", "PV4", 0}, {"c", "", 26}}, path);
  ASSERT_FALSE(mocap.ok());  // PV4 and point 26 are the same point
  EXPECT_THAT(mocap.status().message(),
              HasSubstr("markers 'b' and 'c' both map to point 26 'pv4'"));
  mocap = MapC3dToMarkers(*file, {{"a", "RFT1", 0}, {"b", "PV4", 0}, {"c", "", 5}}, path);
  ASSERT_TRUE(mocap.ok()) << mocap.status();
  EXPECT_EQ(mocap->table.frames(), 450);
  EXPECT_DOUBLE_EQ(mocap->table.timestamps_s[449], 449.0 / 50);
  EXPECT_EQ(mocap->unmapped_points, 23);
  EXPECT_NEAR(mocap->table.positions_m[0], 0.248583, 1e-6);
}

}  // namespace
}  // namespace calib::formats
