#include "calib/testing/simulated_session.h"

#include <utility>

#include "calib/check.h"

namespace calib::testing {

pipeline::SessionData SessionDataFromSimulated(const sim::SimulatedSession& session) {
  pipeline::SessionData out;
  out.id = session.id;
  out.kind = session.loop_fingertips.empty() ? pipeline::SessionKind::kTracking
                                             : pipeline::SessionKind::kLoopClosure;
  out.loop_fingertips = session.loop_fingertips;
  out.marker_ids = session.marker_ids;
  out.mocap_timestamps_s = session.mocap_timestamps_s;
  out.positions_m.resize(session.positions_mm.size());
  for (size_t i = 0; i < session.positions_mm.size(); ++i) {
    out.positions_m[i] = session.positions_mm[i] * 1e-3f;
  }
  out.visible = session.visible;
  out.joints = session.joints;
  out.sensor_timestamps_s = session.sensor_timestamps_s;
  out.raw.assign(session.raw.begin(), session.raw.end());
  return out;
}

std::vector<pipeline::SessionData> SessionsFromSimulation(const sim::Simulation& simulation) {
  std::vector<pipeline::SessionData> out;
  for (const sim::SimulatedSession& s : simulation.sessions) {
    out.push_back(SessionDataFromSimulated(s));
  }
  return out;
}

std::vector<pipeline::JointCalibration> TrueCalibrations(const sim::Simulation& simulation) {
  std::vector<pipeline::JointCalibration> out;
  for (const sim::TrueSensor& s : simulation.truth.sensors) {
    absl::StatusOr<fit::PiecewiseLinearCalibration> table =
        fit::PiecewiseLinearCalibration::Create(s.Table(0.25));
    CALIB_CHECK(table.ok()) << s.joint() << ": " << table.status();
    out.push_back(pipeline::JointCalibration::Manual(*std::move(table)));
  }
  return out;
}

}  // namespace calib::testing
