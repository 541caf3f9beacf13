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

// The built-in hand as a published multi-file model would ship it: main
// document "hand.xml" (<compiler meshdir="meshes">) whose <worldbody> is in
// "parts/worldbody.xml" behind an <include>, plus one extra static body
// "bundle_plate" with a mesh geom from "meshes/plate.stl" (a binary STL
// tetrahedron, TetrahedronStl()). Same joints as the built-in hand, one
// more body. Aborts when models/shadow_hand/hand.xml cannot be read.
ModelBundle BuiltinHandBundle();

// A binary STL of a 1 cm tetrahedron (4 triangles, 284 bytes).
std::string TetrahedronStl();

}  // namespace calib::testing

#endif  // CALIB_CALIB_TESTING_BUILTIN_HAND_H_
