# Benchmarks: print their workload and figures; never asserted in tests.
#   build/bench/ingest_bench --minutes 10 --robots 4
add_executable(ingest_bench ingest_bench.cc)
target_link_libraries(ingest_bench PRIVATE calib_test_support SQLite::SQLite3)
