// Helpers shared by shadow_calibration.cc (parsing) and
// shadow_table_defects.cc (defects, repair, import). Not a public API.
#ifndef CALIB_FORMATS_SHADOW_CALIBRATION_INTERNAL_H_
#define CALIB_FORMATS_SHADOW_CALIBRATION_INTERNAL_H_

#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "formats/shadow_calibration.h"

namespace calib::formats::internal {

// Fewest rows a usable table has.
inline constexpr int kMinPoints = 2;

// The shortest decimal that reads back as `v` ("2400.82", "1162", "0.5").
std::string Num(double v);
// "1162 -> 0 deg".
std::string Row(const ShadowPoint& p);
// "raw 1162 -> 0 deg, 2164 -> 45 deg": every row, or only the `shown` ones
// with "..." for each run left out.
std::string Rows(const std::vector<ShadowPoint>& points, const std::vector<bool>& shown = {});
// "file:line: JOINT: ", the start of every defect message.
std::string DefectPrefix(absl::string_view file, int line, const std::string& joint);

}  // namespace calib::formats::internal

#endif  // CALIB_FORMATS_SHADOW_CALIBRATION_INTERNAL_H_
