# calib_io: readers of mocap file formats (C3D). Only abseil: no MuJoCo or
# gRPC, so the readers can be fuzzed on their own (scripts/fuzz.sh c3d builds
# c3d_fuzzer.cc with clang's libFuzzer; the corpus in fuzz/c3d_corpus is
# replayed through the harness by the ctest c3d_fuzzer_corpus, and by c3d_test).
add_library(calib_io STATIC c3d.cc c3d_parameters.cc)
target_link_libraries(calib_io PUBLIC
  absl::flat_hash_map
  absl::status
  absl::statusor
  absl::strings
  absl::str_format)

calib_test(c3d_test DEPS calib_io)
calib_fuzzer(c3d_fuzzer CORPUS calib/io/fuzz/c3d_corpus DEPS calib_io)
