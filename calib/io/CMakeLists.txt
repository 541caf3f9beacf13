# calib_io: readers of mocap file formats (C3D). Only abseil: no MuJoCo or
# gRPC, so the readers can be fuzzed on their own (scripts/fuzz-c3d.sh builds
# c3d_fuzzer.cc with clang's libFuzzer; the corpus in fuzz/c3d_corpus is also
# replayed by c3d_test).
add_library(calib_io STATIC c3d.cc c3d_parameters.cc)
target_link_libraries(calib_io PUBLIC
  absl::flat_hash_map
  absl::status
  absl::statusor
  absl::strings
  absl::str_format)

calib_test(c3d_test DEPS calib_io)
