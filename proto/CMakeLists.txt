# Generates the C++ messages and gRPC stubs (library calib_proto) and the
# Python package calib_client (build/python, used by tests/python; pip
# install it from there, docs/python.md).

set(CALIB_PROTOS
  calib/v1/robot.proto
  calib/v1/session.proto
  calib/v1/calibration.proto
  calib/v1/calib_service.proto
  grpc_health/v1/health.proto)
# Server-internal records: C++ only.
set(CALIB_INTERNAL_PROTOS calib/internal/batch_summary.proto calib/internal/model_snapshot.proto)
set(GEN_DIR ${CMAKE_BINARY_DIR}/gen)
set(PY_DIR ${CMAKE_BINARY_DIR}/python)
file(MAKE_DIRECTORY ${GEN_DIR})

set(MESSAGE_SRCS)
set(SERVICE_SRCS)
foreach(proto ${CALIB_PROTOS} ${CALIB_INTERNAL_PROTOS})
  get_filename_component(dir ${proto} DIRECTORY)
  get_filename_component(stem ${proto} NAME_WE)
  set(outs
    ${GEN_DIR}/${dir}/${stem}.pb.cc ${GEN_DIR}/${dir}/${stem}.pb.h
    ${GEN_DIR}/${dir}/${stem}.grpc.pb.cc ${GEN_DIR}/${dir}/${stem}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${GEN_DIR} --grpc_out=${GEN_DIR}
      --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
      ${proto}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${proto}
    COMMENT "protoc (C++) ${proto}")
  list(APPEND MESSAGE_SRCS ${GEN_DIR}/${dir}/${stem}.pb.cc)
  list(APPEND SERVICE_SRCS ${GEN_DIR}/${dir}/${stem}.grpc.pb.cc)
endforeach()

# Messages only (no gRPC): what the engine's proto adapter may link.
add_library(calib_messages STATIC ${MESSAGE_SRCS})
target_include_directories(calib_messages PUBLIC ${GEN_DIR} ${Protobuf_INCLUDE_DIRS})
target_link_libraries(calib_messages PUBLIC protobuf::libprotobuf)
target_compile_options(calib_messages PRIVATE -w)
# Messages + service stubs.
add_library(calib_proto STATIC ${SERVICE_SRCS})
target_link_libraries(calib_proto PUBLIC calib_messages gRPC::grpc++)
target_compile_options(calib_proto PRIVATE -w)

# The Python package calib_client (build/python, pip-installable; docs/python.md).
# protoc writes the stubs and their type stubs (--pyi_out, protoc >= 3.20;
# Debian 12 has 3.21.12) into build/python-gen with grpc_python_plugin
# (Debian's python3-grpc-tools is far older than python3-grpcio 1.51);
# python/build_package.py moves them under calib_client/, adds the
# hand-written layer and pyproject.toml, and writes the one-namespace exports.
# It runs with ${Python3_EXECUTABLE} (Debian's /usr/bin/python3, see the top
# CMakeLists.txt), which must have python3-protobuf: the exports come from the
# modules' descriptors.
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
set(PY_GEN_DIR ${CMAKE_BINARY_DIR}/python-gen)
set(PY_SRC_DIR ${CMAKE_SOURCE_DIR}/python)
set(PY_SOURCES
  ${PY_SRC_DIR}/build_package.py
  ${PY_SRC_DIR}/pyproject.toml.in
  ${PY_SRC_DIR}/calib_client/__init__.py
  ${PY_SRC_DIR}/calib_client/client.py
  ${PY_SRC_DIR}/calib_client/samples.py
  ${PY_SRC_DIR}/calib_client/upload.py
  ${PY_SRC_DIR}/calib_client/py.typed)
set(PY_STAMP ${PY_DIR}/calib_client/_api.py)
add_custom_command(
  OUTPUT ${PY_STAMP}
  COMMAND ${CMAKE_COMMAND} -E rm -rf ${PY_GEN_DIR}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${PY_GEN_DIR}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --python_out=${PY_GEN_DIR} --pyi_out=${PY_GEN_DIR} --grpc_python_out=${PY_GEN_DIR}
    --plugin=protoc-gen-grpc_python=${GRPC_PYTHON_PLUGIN}
    ${CALIB_PROTOS}
  COMMAND ${Python3_EXECUTABLE} ${PY_SRC_DIR}/build_package.py
    --generated ${PY_GEN_DIR} --sources ${PY_SRC_DIR} --out ${PY_DIR}
    --version ${PROJECT_VERSION}
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
  DEPENDS ${CALIB_PROTOS} ${PY_SOURCES}
  COMMENT "calib_client Python package (build/python)")
add_custom_target(calib_python_stubs ALL DEPENDS ${PY_STAMP})
