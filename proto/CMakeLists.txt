# tells/v1/*.proto -> one generated library, tells_proto.
add_library(tells_proto tells/v1/tells.proto)
target_link_libraries(tells_proto PUBLIC protobuf::libprotobuf gRPC::grpc++ PRIVATE tells_sanitize)
target_include_directories(tells_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET tells_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
protobuf_generate(TARGET tells_proto LANGUAGE grpc GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
