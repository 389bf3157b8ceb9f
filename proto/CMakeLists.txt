# proto/: the one wire contract (package dem.v1), compiled to the library demproto, plus the
# conversions between its messages and core/'s structs (one place, used by demctl, server, worker).
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

set(DEM_PROTO ${CMAKE_CURRENT_SOURCE_DIR}/dem/v1/dem.proto)
set(DEM_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(DEM_PROTO_SRCS ${DEM_PROTO_OUT}/dem/v1/dem.pb.cc ${DEM_PROTO_OUT}/dem/v1/dem.grpc.pb.cc)
set(DEM_PROTO_HDRS ${DEM_PROTO_OUT}/dem/v1/dem.pb.h ${DEM_PROTO_OUT}/dem/v1/dem.grpc.pb.h)
file(MAKE_DIRECTORY ${DEM_PROTO_OUT})
add_custom_command(
  OUTPUT ${DEM_PROTO_SRCS} ${DEM_PROTO_HDRS}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${DEM_PROTO_OUT}
    --grpc_out=${DEM_PROTO_OUT}
    --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
    ${DEM_PROTO}
  DEPENDS ${DEM_PROTO}
  COMMENT "protoc dem/v1/dem.proto")

add_library(demproto ${DEM_PROTO_SRCS} convert.cpp channel.cpp)
# Generated code is not ours to warn about.
set_source_files_properties(${DEM_PROTO_SRCS} PROPERTIES COMPILE_OPTIONS "-w")
target_include_directories(demproto PUBLIC ${DEM_PROTO_OUT} ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(demproto PUBLIC demcore protobuf::libprotobuf gRPC::grpc++)
