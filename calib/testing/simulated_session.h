// Test and benchmark support: simulator output as pipeline input.
//
// SessionDataFromSimulated converts a sim::SimulatedSession (millimetres,
// uint16 counts) into the SessionData the pipeline reads (metres, doubles),
// the same conversion calibctl's upload performs.
//
// Example:
//   auto sim = sim::Simulate(BuiltinHand(), options);
//   std::vector<pipeline::SessionData> sessions = SessionsFromSimulation(*sim);
#ifndef CALIB_CALIB_TESTING_SIMULATED_SESSION_H_
#define CALIB_CALIB_TESTING_SIMULATED_SESSION_H_

#include <vector>

#include "calib/pipeline/joint_calibration.h"
#include "calib/pipeline/session_data.h"
#include "calib/sim/simulator.h"

namespace calib::testing {

pipeline::SessionData SessionDataFromSimulated(const sim::SimulatedSession& session);

// Every session of the simulation, tracking first.
std::vector<pipeline::SessionData> SessionsFromSimulation(const sim::Simulation& simulation);

// The simulator's true sensor curves as calibrations (spec.sensors order):
// dense tables in 0.25 deg steps, within 1e-4 deg of the curve for the Hall
// sensors and exact for the (affine) potentiometers. Aborts if a table is
// invalid (a simulator bug).
std::vector<pipeline::JointCalibration> TrueCalibrations(const sim::Simulation& simulation);

}  // namespace calib::testing

#endif  // CALIB_CALIB_TESTING_SIMULATED_SESSION_H_
