# calib_storage: the SQLite store (robots, sessions, sample batches, tokens,
# calibration jobs and results).
# Public interface: storage/database.h. The other headers are internal.
add_library(calib_storage STATIC
  active_calibration_ops.cc
  batch_ops.cc
  calibration_ops.cc
  database.cc
  migrations.cc
  reader_pool.cc
  robot_ops.cc
  sqlite.cc
  token_ops.cc
  writer.cc
)
# PUBLIC so the internal unit tests can include sqlite.h / writer.h.
target_link_libraries(calib_storage PUBLIC
  calib_stage
  SQLite::SQLite3
  absl::status
  absl::statusor
  absl::str_format
  absl::strings
  absl::synchronization
  absl::time
  Threads::Threads
)

calib_test(database_test DEPS calib_storage)
calib_test(migrations_test DEPS calib_storage)
calib_test(writer_test DEPS calib_storage)
calib_test(batch_ops_test DEPS calib_storage)
calib_test(calibration_ops_test DEPS calib_storage)
calib_test(active_calibration_ops_test DEPS calib_storage)
