# Fuzz harness of the calibration.yaml reader (scripts/fuzz.sh shadow_calibration),
# compiled from the reader's sources so a fuzz build needs no gRPC stubs.
calib_fuzzer(shadow_calibration_fuzzer CORPUS formats/fuzz/shadow_calibration_corpus
  SOURCES ../shadow_calibration.cc ../shadow_table_defects.cc ../csv.cc
  DEPS calib_messages yaml-cpp absl::strings absl::status absl::statusor)
