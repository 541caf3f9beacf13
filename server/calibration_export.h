// Exporting a calibration result as files: calib's own JSON (schema
// "calib.calibration/1"), Shadow's calibration.yaml (docs/formats.md §2), the
// paper's parameter form, and the robot's MJCF with the identified kinematic
// corrections (calibration_export_model.cc). The layouts are documented field by field in
// docs/export.md.
//
// Purpose: a calibration is only useful once the robot's driver (or a person)
// can load it. Shadow's driver knows nothing of affine or rational curves; it
// interpolates a table piecewise-linearly, so the fitted curve is re-sampled
// into a table dense enough that the driver reproduces it within a stated
// error. The JSON keeps everything (curves, corrections, quality figures,
// transform, sites, loop test) for tools; the paper form keeps just the
// parameters, for people comparing against the paper.
//
// Contract:
//  - A joint's calibrated curve is, in radians,
//      angle = correction_offset_rad + correction_gain * curve(raw)
//    with curve the AffineCurve or RationalCurve (linear beyond [raw_min,
//    raw_max], calib/fit/sensor_models.h). A JointResult whose joint_status is
//    not JOINT_OK kept its manual calibration: the robot config's table for that
//    joint, interpolated the driver's way (calib/fit/manual_calibration.h);
//    its curve and corrections are ignored. The identity correction is gain 1,
//    offset 0: a proto left at its default gain 0 is rejected, not guessed.
//  - Errors: INVALID_ARGUMENT naming the joint (`joints[2] (joint "FFJ4"):
//    ...`) when a JointResult names a joint absent from the config, appears
//    twice, has no curve while JOINT_OK, has a non-finite parameter, a
//    rational curve with the wrong number of coefficients or a pole on its
//    raw range, or (kept manual) an invalid manual table; also for a bad
//    max_error_deg or joint limits. FAILED_PRECONDITION naming the joint when
//    the fitted curve is not strictly monotonic over its Shadow table range.
//  - Output is deterministic: equal inputs give byte-equal text (no clocks,
//    no hash-map order; creation info comes in through ExportContext).
//  - Shadow tables: see ExportShadowYaml.
//
// Example:
//   calib::server::ExportContext ctx;
//   ctx.created_by = "calibd 0.1.0";
//   ctx.create_time = "2024-05-01T12:00:00Z";
//   absl::StatusOr<calib::server::ShadowYamlExport> y =
//       calib::server::ExportShadowYaml(result, robot, 0.05, ctx);
//   if (!y.ok()) return y.status();
//   WriteFile("calibration.yaml", y->yaml);  // y->max_table_points, ...
#ifndef CALIB_SERVER_CALIBRATION_EXPORT_H_
#define CALIB_SERVER_CALIBRATION_EXPORT_H_

#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "calib/robot_spec.h"
#include "calib/v1/calibration.pb.h"
#include "calib/v1/robot.pb.h"

namespace calib::server {

inline constexpr char kCalibrationJsonSchema[] = "calib.calibration/1";
inline constexpr char kPaperFormSchema[] = "calib.paper/1";

// A joint's limits in degrees (the model's range; lower < upper).
struct JointLimitsDeg {
  double lower = 0;
  double upper = 0;
};

// What the exports cannot know from the result and the robot alone. All
// optional; empty strings are written as empty.
struct ExportContext {
  // Who wrote the file and when, e.g. "calibd 0.1.0" and the calibration's
  // finish time in RFC 3339. Passed in (never read from the clock) so the
  // output stays deterministic.
  std::string created_by;
  std::string create_time;
  // Joint limits by joint name, from the compiled model. When a joint has
  // them, its tables also reach the raws at which its calibration gives the
  // limit angles (clamped to the 12-bit ADC range 0..4095): the driver will
  // see those raws even if the calibration sessions never did.
  std::map<std::string, JointLimitsDeg> joint_limits_deg;
};

// Joint `joint`'s calibrated angle at `raw`, degrees (see the contract above:
// the fitted curve with its corrections, or for joint_status != JOINT_OK the config's
// manual table). Errors as above; also INVALID_ARGUMENT for a non-finite raw.
absl::StatusOr<double> JointAngleDeg(const calib::v1::JointResult& joint,
                                     const calib::v1::RobotConfig& config, double raw);

// calib's JSON, schema "calib.calibration/1" (docs/export.md): keys in a fixed
// documented order, two-space indent, numbers in shortest round-trip form
// (parsing gives back the exact doubles), non-finite figures as null.
absl::StatusOr<std::string> ExportJson(const calib::v1::CalibrationResult& result,
                                       const calib::v1::Robot& robot,
                                       const ExportContext& context = {});

// One joint's table in a Shadow export.
struct ShadowJointTable {
  std::string joint;
  bool fitted = false;  // false: the config's manual table, unchanged
  // The rows as written (increasing angle, like Shadow's jig tables).
  std::vector<CalibrationPoint> points;
  // The table range the error bound holds over (fitted joints; 0 otherwise).
  double raw_min = 0;
  double raw_max = 0;
  // Largest |driver interpolation - fitted curve| over [raw_min, raw_max]
  // (0 for manual tables: the table is the calibration).
  double max_error_deg = 0;
};

struct ShadowYamlExport {
  std::string yaml;
  int max_table_points = 0;                // over every joint in the file
  double max_interpolation_error_deg = 0;  // over every joint in the file
  std::vector<ShadowJointTable> joints;    // in file order
};

// Shadow-style calibration.yaml: `sr_calibrations: [ ["FFJ3", [[raw, deg],
// ...]], ... ]` (the flow-list form the driver reads), one row per joint of the
// result in result order, then every config sensor the result does not
// mention with its manual table (so the file stays complete for the driver).
// No `sr_calibrations_coupled` section is written: keep the robot's own.
//
// A fitted joint's table range is the union of the fitted raw range (the
// rational curve's [raw_min, raw_max] widened by one count each side, and the
// JointResult's covered range), the config's manual table range and, with
// ExportContext limits, the raws of the limit angles; rounded outward to
// whole counts. Over it:
//  - the curve must be strictly monotonic (checked every 0.25 count), else
//    FAILED_PRECONDITION: the driver rejects non-monotonic tables;
//  - the rows sit on the curve at whole counts, always including
//    floor(raw_min) and ceil(raw_max) of a rational curve: beyond them the
//    curve is linear, so the table is exact there and the driver's
//    extrapolation past the table equals the curve; angles rounded to 1e-6;
//  - each segment is made as long as possible while the chord stays within
//    max_error_deg of the curve (greedy, binary search on the segment end,
//    deviation checked every 0.25 count); the error is then re-measured on
//    the written table with PiecewiseLinearCalibration and reported.
//    FAILED_PRECONDITION if whole-count rows cannot meet the bound.
// Joints kept manual emit the config's table rows unchanged (order and
// values). max_error_deg must be finite and in [1e-4, 10] (INVALID_ARGUMENT).
absl::StatusOr<ShadowYamlExport> ExportShadowYaml(const calib::v1::CalibrationResult& result,
                                                  const calib::v1::Robot& robot,
                                                  double max_error_deg = 0.05,
                                                  const ExportContext& context = {});

// The paper's parameter form as YAML (schema "calib.paper/1"): per joint the
// affine slope/offset or the rational mu, sigma, p1..p4, q1, q2, the raw range
// and the corrections; joints kept manual carry their manual table.
absl::StatusOr<std::string> ExportPaperForm(const calib::v1::CalibrationResult& result,
                                            const calib::v1::Robot& robot,
                                            const ExportContext& context = {});

// The robot's MJCF (`mjcf`, the whole document the robot was created with)
// with result.model's corrected geometry written in: for each
// CorrectedBody its body's `pos` (found through the body's sensor joint),
// for each CorrectedJoint its `axis`, set explicitly so that no default
// class overrides it, and its `pos` when the anchor moved (AXIS_SHIFT);
// numbers in the shortest %g form, at least 9 digits, that reads back as the
// exact stored double. Everything else is byte-for-byte the input: the edits are
// made in the original text (found with tinyxml2, checked by re-parsing), so
// names, structure, comments and layout are kept; a comment before the root
// element says what was corrected. Without identification
// (!result.model().identification_ran()) the document is returned unchanged
// but for that comment, which says so: a driver pipeline always gets a valid
// file.
// Errors: INVALID_ARGUMENT for malformed XML or a corrected value that is
// not 3 finite numbers (or a zero axis); FAILED_PRECONDITION for an MJCF
// using <compiler coordinate="global"> (positions would be world
// coordinates) or <include>, or one that lacks a corrected joint or whose
// body there has another name or another nominal pos (not the model the
// calibration was computed with).
absl::StatusOr<std::string> ExportCorrectedMjcf(const calib::v1::CalibrationResult& result,
                                                std::string_view mjcf,
                                                const calib::v1::Robot& robot,
                                                const ExportContext& context = {});

}  // namespace calib::server

#endif  // CALIB_SERVER_CALIBRATION_EXPORT_H_
