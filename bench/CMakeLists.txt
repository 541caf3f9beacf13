# Benchmarks: print their workload and figures; never asserted in tests.
#   build/bench/ingest_bench [--robots 100] [--seconds 20]   (or --minutes 10 --robots 4)
add_executable(ingest_bench ingest_bench.cc)
target_link_libraries(ingest_bench PRIVATE calib_test_support SQLite::SQLite3)

#   taskset -c 0 build/bench/engine_bench [--seed 7] [--minutes 10] [--no-ablations]
add_executable(engine_bench engine_bench.cc)
target_link_libraries(engine_bench PRIVATE calib_calibrate calib_test_sessions)

#   build/bench/jobs_bench [--minutes 10]
add_executable(jobs_bench jobs_bench.cc)
target_link_libraries(jobs_bench PRIVATE calib_test_support)

#   build/bench/uncertainty_bench [--seeds 20] [--minutes 2] [--first-seed 1]
add_executable(uncertainty_bench uncertainty_bench.cc)
target_link_libraries(uncertainty_bench PRIVATE calib_calibrate calib_test_sessions)

#   taskset -c 0,1 build/bench/bundle_solver_bench [--seed 7] [--minutes 2] [--pose-frames 3000] [--no-tight]
add_executable(bundle_solver_bench bundle_solver_bench.cc ceres_bundle.cc)
target_link_libraries(bundle_solver_bench PRIVATE calib_calibrate calib_test_sessions Ceres::ceres)
