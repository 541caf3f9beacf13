// Test support: the built-in robot's config and synthetic sample batches with
// fixed seeds (geometry-free: the data plane only needs well-formed samples).
#ifndef CALIB_TESTS_TEST_DATA_H_
#define CALIB_TESTS_TEST_DATA_H_

#include <cstdint>
#include <string>

#include "calib/v1/robot.pb.h"
#include "calib/v1/session.pb.h"

namespace calib::testing {

// models/shadow_hand/robot.json (from $CALIB_MODELS_DIR or ./models).
v1::RobotConfig BuiltinConfig();

struct BatchSpec {
  int64_t seq = 0;
  int mocap_frames = 480;     // 1 s at 480 Hz
  int sensor_samples = 1000;  // 1 s at 1 kHz
  uint32_t seed = 1;
  double mocap_rate_hz = 480;
  double sensor_rate_hz = 1000;
};

// Batch `spec.seq` of a continuous session: timestamps continue where batch
// seq-1 ended, every config marker and joint is a column, ~5% of markers
// invisible.
v1::SampleBatch MakeBatch(const v1::RobotConfig& config, const BatchSpec& spec);

}  // namespace calib::testing

#endif  // CALIB_TESTS_TEST_DATA_H_
