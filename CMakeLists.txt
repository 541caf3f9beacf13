cmake_minimum_required(VERSION 3.25)
project(calib VERSION 0.1.0 LANGUAGES CXX C)

# calib: joint-sensor calibration of dexterous hands from motion capture,
# served over gRPC. Every dependency comes from Debian 12 packages
# (scripts/install-deps.sh).

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)        # FindProtobuf module: 3.21 ships no config
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(mujoco REQUIRED)
find_package(Ceres REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 QUIET)
find_package(OpenSSL REQUIRED)
find_package(GTest REQUIRED)
# Debian's python3 carries python3-grpcio/python3-protobuf; a pyenv or venv
# python earlier on PATH would not.
if(EXISTS /usr/bin/python3 AND NOT Python3_EXECUTABLE)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 REQUIRED COMPONENTS Interpreter)

# Where the built-in robot models live (calibd --models-dir overrides).
set(CALIB_MODELS_DIR "${CMAKE_SOURCE_DIR}/models" CACHE PATH "built-in models")

include(CTest)
enable_testing()

# calib_test(NAME [DEPS lib...] [ARGS ...]): the unit test NAME.cc beside the
# unit it tests, linked with gtest_main, run from the source root so tests can
# find models/ and tests/data/.
function(calib_test name)
  cmake_parse_arguments(T "" "" "DEPS;ARGS;LABELS" ${ARGN})
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${T_DEPS} GTest::gtest GTest::gmock GTest::gtest_main)
  add_test(NAME ${name} COMMAND ${name} ${T_ARGS} WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  set_tests_properties(${name} PROPERTIES
    ENVIRONMENT "CALIBD=$<TARGET_FILE:calibd>;CALIBCTL=$<TARGET_FILE:calibctl>;CALIB_MODELS_DIR=${CALIB_MODELS_DIR}"
    TIMEOUT 600)
  if(T_LABELS)
    set_tests_properties(${name} PROPERTIES LABELS "${T_LABELS}")
  endif()
endfunction()

# Fuzz harnesses. Each harness FOO_fuzzer.cc defines LLVMFuzzerTestOneInput.
# With -DCALIB_FUZZ=ON (clang only; scripts/fuzz.sh makes such a build in its
# own directory) everything is compiled with ASan and UBSan and the harnesses
# link libFuzzer. Normally (g++) each harness links a replay main instead and
# the ctest FOO_fuzzer_corpus runs its committed corpus through it, so every
# corpus input is a regression test of the normal build.
option(CALIB_FUZZ "build the fuzz harnesses with libFuzzer, ASan and UBSan (clang)" OFF)
if(CALIB_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "CALIB_FUZZ needs clang (libFuzzer); got ${CMAKE_CXX_COMPILER_ID}")
  endif()
  set(CALIB_SANITIZERS address,undefined,float-cast-overflow)
  add_compile_options(-fsanitize=fuzzer-no-link,${CALIB_SANITIZERS}
    -fno-sanitize-recover=undefined,float-cast-overflow -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=${CALIB_SANITIZERS})
endif()

# calib_fuzzer(NAME CORPUS dir [SOURCES ...] [DEPS lib...]): the harness
# NAME.cc (plus SOURCES), its corpus folder relative to the source root.
function(calib_fuzzer name)
  cmake_parse_arguments(F "" "CORPUS" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${name}.cc ${F_SOURCES})
  target_link_libraries(${name} PRIVATE ${F_DEPS})
  if(CALIB_FUZZ)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  else()
    target_link_libraries(${name} PRIVATE calib_fuzz_replay)
    add_test(NAME ${name}_corpus COMMAND ${name} ${F_CORPUS} WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
    set_tests_properties(${name}_corpus PROPERTIES LABELS fuzz TIMEOUT 600
      ENVIRONMENT "CALIB_MODELS_DIR=${CALIB_MODELS_DIR}")
  endif()
endfunction()

include_directories(${CMAKE_SOURCE_DIR})

add_subdirectory(proto)
add_subdirectory(calib)
add_subdirectory(storage)
add_subdirectory(formats)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(tests)
add_subdirectory(bench)
