// libFuzzer target for the Shadow calibration.yaml reader, which calibd runs
// on client bytes (ImportManualCalibration) and calibctl on the lab's files:
// bytes -> ParseShadowCalibration -> ImportShadowCalibration into the
// built-in hand's config, without and with repairs.
//
// The contract: any input is either read or refused with INVALID_ARGUMENT
// whose message starts with the file name (yaml-cpp's exceptions never
// escape); an import either succeeds or is INVALID_ARGUMENT; and every table
// an import puts into the config is one the server accepts (at least two
// points, finite, raw within 0..65535 and distinct, the angle strictly
// monotonic in raw). A crash, a sanitizer report or a failed CALIB_CHECK is
// a bug in formats/shadow_calibration.cc or formats/shadow_table_defects.cc.
//
//   scripts/fuzz.sh shadow_calibration 600   # corpus: formats/fuzz/shadow_calibration_corpus
#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "calib/check.h"
#include "formats/shadow_calibration.h"

namespace {

const calib::v1::RobotConfig& BuiltinConfig() {
  static const calib::v1::RobotConfig* config = [] {
    const char* dir = std::getenv("CALIB_MODELS_DIR");
    const std::string path = std::string(dir != nullptr ? dir : "models") + "/shadow_hand/robot.json";
    std::ifstream in(path);
    std::stringstream json;
    json << in.rdbuf();
    auto* parsed = new calib::v1::RobotConfig;
    CALIB_CHECK(google::protobuf::util::JsonStringToMessage(json.str(), parsed).ok())
        << path << " (run from the source root)";
    return parsed;
  }();
  return *config;
}

// What the server's validator asks of a manual table.
void CheckAcceptable(const calib::v1::JointSensor& sensor) {
  std::vector<std::pair<double, double>> rows;
  for (const calib::v1::CalibrationPoint& p : sensor.manual_calibration()) {
    CALIB_CHECK(std::isfinite(p.raw()) && std::isfinite(p.angle_deg())) << sensor.joint();
    CALIB_CHECK(p.raw() >= 0 && p.raw() <= calib::formats::kShadowMaxRaw) << sensor.joint();
    rows.emplace_back(p.raw(), p.angle_deg());
  }
  CALIB_CHECK(rows.size() >= 2) << sensor.joint() << ": fewer than 2 points";
  std::sort(rows.begin(), rows.end());
  const bool rising = rows[1].second > rows[0].second;
  for (size_t i = 1; i < rows.size(); ++i) {
    CALIB_CHECK(rows[i].first > rows[i - 1].first) << sensor.joint() << ": repeated raw";
    CALIB_CHECK(rising ? rows[i].second > rows[i - 1].second
                       : rows[i].second < rows[i - 1].second)
        << sensor.joint() << ": not strictly monotonic";
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<calib::formats::ShadowCalibrationFile> file =
      calib::formats::ParseShadowCalibration(text, "fuzz.yaml");
  if (!file.ok()) {
    CALIB_CHECK(file.status().code() == absl::StatusCode::kInvalidArgument) << file.status();
    CALIB_CHECK(absl::StartsWith(file.status().message(), "fuzz.yaml")) << file.status();
    return 0;
  }
  for (bool repair : {false, true}) {
    calib::v1::RobotConfig config = BuiltinConfig();
    calib::formats::ShadowImportOptions options;
    options.repair_tables = repair;
    absl::StatusOr<calib::formats::ShadowImportSummary> summary =
        calib::formats::ImportShadowCalibration(*file, options, config);
    if (!summary.ok()) {
      CALIB_CHECK(summary.status().code() == absl::StatusCode::kInvalidArgument)
          << summary.status();
      continue;
    }
    for (const std::string& joint : summary->imported) {
      bool found = false;
      for (const calib::v1::JointSensor& sensor : config.sensors()) {
        if (sensor.joint() != joint) continue;
        CheckAcceptable(sensor);
        found = true;
      }
      CALIB_CHECK(found) << joint << " was imported but is no sensor of the config";
    }
  }
  return 0;
}
