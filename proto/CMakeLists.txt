# Generates the C++ messages and gRPC stubs (library calib_proto) and the
# Python stubs (build/python, used by tests/python and research scripts).

set(CALIB_PROTOS
  calib/v1/robot.proto
  calib/v1/session.proto
  calib/v1/calibration.proto
  calib/v1/calib_service.proto
  grpc_health/v1/health.proto)
# Server-internal records: C++ only.
set(CALIB_INTERNAL_PROTOS calib/internal/batch_summary.proto)
set(GEN_DIR ${CMAKE_BINARY_DIR}/gen)
set(PY_DIR ${CMAKE_BINARY_DIR}/python)
file(MAKE_DIRECTORY ${GEN_DIR} ${PY_DIR})

set(MESSAGE_SRCS)
set(SERVICE_SRCS)
set(PY_OUTS)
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
foreach(proto ${CALIB_PROTOS})
  get_filename_component(dir ${proto} DIRECTORY)
  get_filename_component(stem ${proto} NAME_WE)
  list(APPEND PY_OUTS ${PY_DIR}/${dir}/${stem}_pb2.py ${PY_DIR}/${dir}/${stem}_pb2_grpc.py)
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

# Python stubs: protoc + grpc_python_plugin (Debian's python3-grpc-tools is far
# older than python3-grpcio 1.51). Packages get __init__.py so that
# `import calib.v1.calib_service_pb2` works with build/python on sys.path.
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
string(REPLACE ";" " " _protos "${CALIB_PROTOS}")
add_custom_command(
  OUTPUT ${PY_OUTS}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --python_out=${PY_DIR} --grpc_python_out=${PY_DIR}
    --plugin=protoc-gen-grpc_python=${GRPC_PYTHON_PLUGIN}
    ${CALIB_PROTOS}
  COMMAND ${CMAKE_COMMAND} -E touch
    ${PY_DIR}/calib/__init__.py ${PY_DIR}/calib/v1/__init__.py
    ${PY_DIR}/grpc_health/__init__.py ${PY_DIR}/grpc_health/v1/__init__.py
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
  DEPENDS ${CALIB_PROTOS}
  COMMENT "protoc (Python) calib stubs")
add_custom_target(calib_python_stubs ALL DEPENDS ${PY_OUTS})
