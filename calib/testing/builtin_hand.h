// Test support for engine tests: the built-in Shadow hand, composed once per
// test binary.
//
// Example:
//   const ComposedModel& hand = calib::testing::BuiltinHand();
//   auto data = hand.model.MakeData();
#ifndef CALIB_CALIB_TESTING_BUILTIN_HAND_H_
#define CALIB_CALIB_TESTING_BUILTIN_HAND_H_

#include <string>

#include "calib/compose.h"

namespace calib::testing {

// $CALIB_MODELS_DIR (set by ctest), else "models" (tests run from the repo root).
std::string ModelsDir();

// models/shadow_hand/hand.xml composed with its robot.json. Aborts the test
// binary with the error when either does not load: every test needs it.
const ComposedModel& BuiltinHand();

}  // namespace calib::testing

#endif  // CALIB_CALIB_TESTING_BUILTIN_HAND_H_
