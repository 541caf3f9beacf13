# Fuzz harnesses of the server's input checks (scripts/fuzz.sh). They compile
# the checked files themselves rather than link calib_server, so a fuzz build
# (ASan + UBSan + libFuzzer) does not have to build the whole server.
calib_fuzzer(upload_batch_fuzzer CORPUS server/fuzz/upload_batch_corpus
  SOURCES ../sample_batches.cc ../resource_names.cc
  DEPS calib_spec_proto absl::flat_hash_set absl::str_format OpenSSL::Crypto)
calib_fuzzer(robot_config_fuzzer CORPUS server/fuzz/robot_config_corpus
  SOURCES ../robot_validation.cc ../resource_names.cc
  DEPS calib_compose calib_spec_proto absl::strings absl::str_format)
