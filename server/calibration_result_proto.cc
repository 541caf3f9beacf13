// The engine's CalibrationResult as the wire's calib.v1.CalibrationResult
// (declared in calibration_runner.h).
#include <algorithm>
#include <cmath>
#include <limits>

#include "calib/pipeline/calibrate.h"
#include "calib/pipeline/stage_proto.h"
#include "server/calibration_runner.h"

namespace calib::server {
namespace {

constexpr double kDeg = M_PI / 180;
// Points of the sampled curve each joint carries for plots.
constexpr int kCurvePoints = 33;

v1::SensorKind KindToProto(SensorKind kind) {
  return kind == SensorKind::kHall ? v1::HALL : v1::POTENTIOMETER;
}

void ConsistencyToProto(const pipeline::ModelConsistency& c, const RobotSpec& spec,
                        v1::ModelConsistency* out) {
  out->set_reference_chi2_per_dof(c.reference_ratio);
  out->set_reference_from_markers(c.reference_from_markers);
  out->set_mismatch(c.mismatch);
  for (const pipeline::BodyConsistency& b : c.bodies) {
    v1::BodyConsistency* p = out->add_bodies();
    p->set_body(b.name);
    for (int m : b.markers) p->add_markers(spec.markers[m].id);
    p->set_chi2(b.chi2);
    p->set_dof(b.dof);
    p->set_chi2_per_dof(b.ratio);
    p->set_excess(b.excess);
    p->set_excess_sigma(b.excess_sigma);
    p->set_reference(b.reference);
    p->set_mismatch(b.mismatch);
  }
}

v1::KinematicCorrectionKind CorrectionKindToProto(pipeline::KinematicParameterKind kind) {
  switch (kind) {
    case pipeline::KinematicParameterKind::kAxisTilt:
      return v1::AXIS_TILT;
    case pipeline::KinematicParameterKind::kBodyShift:
      return v1::BODY_SHIFT;
    case pipeline::KinematicParameterKind::kAxisShift:
      return v1::AXIS_SHIFT;
  }
  return v1::KINEMATIC_CORRECTION_KIND_UNSPECIFIED;
}

std::string BodyName(const mjModel& m, int body) {
  const char* name = mj_id2name(&m, mjOBJ_BODY, body);
  return name != nullptr ? name : "";
}

std::string JointName(const mjModel& m, int joint) {
  const char* name = mj_id2name(&m, mjOBJ_JOINT, joint);
  return name != nullptr ? name : "";
}

template <typename Repeated>
void AddVec3(const mjtNum* v, Repeated* out) {
  for (int a = 0; a < 3; ++a) out->Add(v[a]);
}

}  // namespace

void ModelFidelityToProto(const pipeline::TrackingResult& tracking, const ComposedModel& composed,
                          v1::ModelFidelity* out) {
  const RobotSpec& spec = composed.spec;
  ConsistencyToProto(tracking.consistency, spec, out->mutable_nominal());
  if (!tracking.kinematics.has_value()) return;
  const pipeline::KinematicEstimate& k = *tracking.kinematics;
  out->set_identification_ran(true);
  if (tracking.corrected_consistency.has_value()) {
    ConsistencyToProto(*tracking.corrected_consistency, spec, out->mutable_corrected());
  }
  const mjModel& nominal = composed.model.mj();
  const mjModel& corrected = k.corrected->model.mj();
  // MuJoCo ids in order of first mention; per body the joint that named it.
  std::vector<int> joints;
  std::vector<std::pair<int, int>> bodies;

  for (size_t i = 0; i < k.params.size(); ++i) {
    const pipeline::KinematicParameter& param = k.params[i];
    const int jid = composed.sensor_joint_ids[param.joint];
    const int body = nominal.jnt_bodyid[jid];
    const bool tilt = param.kind == pipeline::KinematicParameterKind::kAxisTilt;
    // Tilts in degrees, shifts in millimetres: the sizes people read.
    const double scale = tilt ? 1 / kDeg : 1e3;
    v1::KinematicCorrection* p = out->add_corrections();
    p->set_name(pipeline::KinematicParameterName(composed, param));
    p->set_joint(spec.sensors[param.joint].joint);
    p->set_body(BodyName(nominal, body));
    p->set_kind(CorrectionKindToProto(param.kind));
    p->set_component(param.component);
    for (int a = 0; a < 3; ++a) p->add_direction(param.direction[a]);
    p->set_unit(tilt ? v1::DEG : v1::MM);
    p->set_value(k.values[i] * scale);
    p->set_unprojected_value(k.unprojected_values[i] * scale);
    p->set_prior_sigma(param.prior_sigma * scale);
    p->set_posterior_sigma(k.analysis.posterior_sigma[i] * scale);
    p->set_data_sigma(k.analysis.data_sigma[i] * scale);
    p->set_identified(k.analysis.identified[i] != 0);
    if (std::find(joints.begin(), joints.end(), jid) == joints.end()) joints.push_back(jid);
    if (param.kind == pipeline::KinematicParameterKind::kBodyShift &&
        std::none_of(bodies.begin(), bodies.end(), [&](const std::pair<int, int>& b) { return b.first == body; })) {
      bodies.emplace_back(body, jid);
    }
  }
  out->set_identified_rank(k.analysis.identified_rank);
  for (const auto& [body, jid] : bodies) {
    v1::CorrectedBody* p = out->add_bodies();
    p->set_body(BodyName(nominal, body));
    p->set_joint(JointName(nominal, jid));
    AddVec3(corrected.body_pos + 3 * body, p->mutable_pos_m());
    AddVec3(nominal.body_pos + 3 * body, p->mutable_nominal_pos_m());
  }
  for (int jid : joints) {
    v1::CorrectedJoint* p = out->add_joints();
    p->set_joint(JointName(nominal, jid));
    p->set_body(BodyName(nominal, nominal.jnt_bodyid[jid]));
    AddVec3(corrected.jnt_axis + 3 * jid, p->mutable_axis());
    AddVec3(nominal.jnt_axis + 3 * jid, p->mutable_nominal_axis());
    AddVec3(corrected.jnt_pos + 3 * jid, p->mutable_pos_m());
    AddVec3(nominal.jnt_pos + 3 * jid, p->mutable_nominal_pos_m());
  }
}

void LoopStatsToProto(const pipeline::LoopTestStats& s, v1::LoopTestStats* out) {
  out->set_frames(s.frames);
  out->set_mean_m(s.mean_m);
  out->set_median_m(s.median_m);
  out->set_p95_m(s.p95_m);
  out->set_max_m(s.max_m);
}

void LoopTestToProto(const std::string& session, const pipeline::LoopTestStats& manual,
                     const pipeline::LoopTestStats& calibrated, v1::LoopTestResult* out) {
  out->set_session(session);
  out->set_thumb(calibrated.thumb);
  out->set_finger(calibrated.finger);
  LoopStatsToProto(manual, out->mutable_manual());
  LoopStatsToProto(calibrated, out->mutable_calibrated());
  // One time axis: both sides are evaluated on the same frames.
  for (double t : calibrated.series_time_s) out->add_time_s(t);
  for (double e : manual.series_error_m) out->add_manual_error_m(static_cast<float>(e));
  for (double e : calibrated.series_error_m) {
    out->add_calibrated_error_m(static_cast<float>(e));
  }
}

v1::CalibrationResult ResultToProto(const pipeline::CalibrationResult& result,
                                    const ComposedModel& composed,
                                    const std::vector<std::string>& tracking_session_names,
                                    const std::vector<const pipeline::SessionData*>& tracking) {
  v1::CalibrationResult out;
  const RobotSpec& spec = composed.spec;
  for (size_t k = 0; k < result.joints.size(); ++k) {
    const pipeline::JointResult& j = result.joints[k];
    const pipeline::JointCalibration& c = result.calibration[k];
    v1::JointResult* p = out.add_joints();
    p->set_joint(j.joint);
    p->set_kind(KindToProto(j.kind));
    p->set_joint_status(pipeline::JointStatusToProto(j.status));
    p->set_message(j.message);
    if (c.source() == pipeline::JointCalibration::Source::kFitted &&
        j.status == pipeline::JointStatus::kOk) {
      const fit::SensorFit& f = c.fit();
      if (f.kind == SensorKind::kHall) {
        v1::RationalCurve* r = p->mutable_rational();
        r->set_mu(f.rational.mu);
        r->set_sigma(f.rational.sigma);
        for (double v : f.rational.p) r->add_p(v);
        for (double v : f.rational.q) r->add_q(v);
        r->set_raw_min(f.rational.raw_min);
        r->set_raw_max(f.rational.raw_max);
      } else {
        p->mutable_affine()->set_slope_rad_per_count(f.affine.a);
        p->mutable_affine()->set_offset_rad(f.affine.b);
      }
      p->set_correction_offset_rad(c.correction_offset_rad());
      p->set_correction_gain(c.correction_gain());
      for (const CalibrationPoint& pt : c.Curve(j.raw_min, j.raw_max, kCurvePoints)) {
        v1::CalibrationPoint* q = p->add_curve_points();
        q->set_raw(pt.raw);
        q->set_angle_deg(pt.angle_deg);
      }
    } else {
      p->set_correction_gain(1);
    }
    for (const CalibrationPoint& pt : j.fit_samples) {
      v1::CalibrationPoint* q = p->add_fit_samples();
      q->set_raw(pt.raw);
      q->set_angle_deg(pt.angle_deg);
    }
    p->set_residual_rms_deg(j.residual_rms_deg);
    p->set_samples(j.num_samples);
    p->set_covered_range_fraction(j.covered_range_fraction);
    p->set_raw_min(j.raw_min);
    p->set_raw_max(j.raw_max);
    p->set_zero_sigma_deg(j.zero_sigma_deg);
    p->set_zero_gauge_sigma_deg(j.zero_gauge_sigma_deg);
    p->set_sigma_rms_deg(j.sigma_rms_deg);
    for (const pipeline::SigmaPoint& pt : j.sigma_band) {
      v1::SigmaPoint* q = p->add_sigma_band();
      q->set_raw(pt.raw);
      q->set_sigma_deg(pt.sigma_deg);
    }
    p->set_raw_outside_table_fraction(j.raw_outside_table_fraction);
    p->set_max_change_vs_manual_deg(j.max_change_vs_manual_deg);
    p->set_loop_corrected(j.loop_corrected);
    for (const std::string& w : j.warnings) p->add_warnings(w);
  }
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out.add_rotation(result.rotation(r, c));
    out.add_translation_m(result.translation_m[r]);
  }
  for (size_t m = 0; m < spec.markers.size(); ++m) {
    v1::MarkerResult* p = out.add_markers();
    p->set_id(spec.markers[m].id);
    for (int a = 0; a < 3; ++a) {
      p->add_measured_m(spec.markers[m].position_m[a]);
      p->add_identified_m(result.sites[m][a]);
    }
    p->set_shift_m(result.site_shift_m[m]);
    p->set_visible_samples(result.markers[m].visible_samples);
    p->set_outlier_samples(result.markers[m].outlier_samples);
    p->set_residual_rms_m(result.markers[m].rms_m);
  }
  out.set_residual_rms_m(result.residual_rms_m);
  out.set_clock_offset_s(result.clock_offset_s);
  out.set_clock_offset_estimated(result.clock_offset_estimated);
  // Loop sessions carry their resource name as their id (LoadSessionData).
  for (const pipeline::LoopValidation& v : result.loop_test) {
    v1::LoopTestResult* p = out.add_loop_test();
    LoopTestToProto(v.session_id, v.manual, v.calibrated, p);
    if (v.consistency.has_value()) {
      const pipeline::LoopConsistency& c = *v.consistency;
      v1::LoopConsistency* pc = p->mutable_consistency();
      pc->set_frames(c.frames);
      pc->set_rms_m(c.rms_m);
      pc->set_noise_rms_m(c.noise_part_m);
      pc->set_curve_rms_m(c.curve_part_m);
      pc->set_noise_ratio(c.noise_ratio);
      pc->set_excess_m(c.excess_m);
      pc->set_mismatch(c.mismatch);
      pc->set_within_curve_uncertainty(c.within_curve_uncertainty);
    }
  }
  for (const std::string& w : result.warnings) out.add_warnings(w);
  for (const pipeline::StageTime& t : result.stage_times) {
    v1::StageTime* p = out.add_stage_times();
    p->set_stage(pipeline::StageToProto(t.stage));
    p->set_seconds(t.seconds);
  }
  out.set_alignment_iterations(result.tracking.rounds);
  ModelFidelityToProto(result.tracking, composed, out.mutable_model());
  // Per-frame angles of the final pass, NaN where not valid.
  for (size_t si = 0; si < result.tracking.sessions.size() && si < tracking.size(); ++si) {
    const pipeline::TrackedSession& t = result.tracking.sessions[si];
    v1::SessionAngles* a = out.add_angles();
    a->set_session(si < tracking_session_names.size() ? tracking_session_names[si] : "");
    for (const SensorSpec& s : spec.sensors) a->add_joints(s.joint);
    const int n = static_cast<int>(spec.sensors.size());
    for (size_t i = 0; i < t.frames.size(); ++i) {
      a->add_timestamps_s(tracking[si]->mocap_timestamps_s[t.frames[i]]);
      for (int k = 0; k < n; ++k) {
        a->add_angles_deg(
            t.valid(i, k) ? static_cast<float>(t.angles_rad(k, static_cast<Eigen::Index>(i)) / kDeg)
                          : std::numeric_limits<float>::quiet_NaN());
      }
    }
  }
  return out;
}

}  // namespace calib::server
