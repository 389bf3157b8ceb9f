# client/python/: the Python client, package demservice (client/python/demservice). Its gRPC stubs
# are generated at build time into this folder of the build tree (BUILD/client/python/dem/v1/
# dem_pb2.py, dem_pb2_grpc.py) and never checked in: PYTHONPATH=BUILD/client/python:client/python.
#
# They are made by the protoc of the C++ build with the Python plugin of the same gRPC
# (protobuf-compiler-grpc's grpc_python_plugin): Debian 12's python3-grpc-tools bundles protoc 3.6,
# which refuses dem.proto's proto3 `optional` fields. The generated code runs on Debian's
# python3-grpcio and python3-protobuf (deploy/bootstrap.sh).
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin)
# Debian's interpreter first (its dist-packages hold python3-grpcio, -pandas, -pytest), not another
# python3 found earlier on PATH.
find_program(DEM_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT DEM_PYTHON3)
  find_program(DEM_PYTHON3 NAMES python3)
endif()
if(NOT GRPC_PYTHON_PLUGIN)
  # Never a silent skip of the Python client and its tests: protobuf-compiler-grpc is one of the
  # build's own packages (deploy/bootstrap.sh).
  message(FATAL_ERROR "grpc_python_plugin not found: install protobuf-compiler-grpc (deploy/bootstrap.sh)")
endif()

set(DEM_PYTHON_STUBS_DIR ${CMAKE_CURRENT_BINARY_DIR} CACHE INTERNAL "where the Python stubs are generated")
set(stubs ${CMAKE_CURRENT_BINARY_DIR}/dem/v1/dem_pb2.py ${CMAKE_CURRENT_BINARY_DIR}/dem/v1/dem_pb2_grpc.py)
add_custom_command(
  OUTPUT ${stubs}
  COMMAND protobuf::protoc
    --proto_path=${PROJECT_SOURCE_DIR}/proto
    --python_out=${CMAKE_CURRENT_BINARY_DIR}
    --grpc_out=${CMAKE_CURRENT_BINARY_DIR}
    --plugin=protoc-gen-grpc=${GRPC_PYTHON_PLUGIN}
    ${PROJECT_SOURCE_DIR}/proto/dem/v1/dem.proto
  DEPENDS ${PROJECT_SOURCE_DIR}/proto/dem/v1/dem.proto
  COMMENT "protoc dem/v1/dem.proto (Python stubs)")
add_custom_target(demservice_python_stubs ALL DEPENDS ${stubs})
