# Fuzz harnesses of the engine (see calib_fuzzer() in the top-level
# CMakeLists.txt and scripts/fuzz.sh), and the replay main every harness links
# in the normal build.
add_library(calib_fuzz_replay STATIC replay_main.cc)

calib_fuzzer(mjcf_fuzzer CORPUS calib/fuzz/mjcf_corpus DEPS calib_compose)
