# tells/v1/*.proto -> generated libraries: tells_result_proto (results, protobuf only:
# what the job library needs) and tells_proto (the services, gRPC).
add_library(tells_result_proto tells/v1/result.proto)
target_link_libraries(tells_result_proto PUBLIC protobuf::libprotobuf PRIVATE tells_sanitize)
target_include_directories(tells_result_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET tells_result_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})

add_library(tells_proto tells/v1/tells.proto)
target_link_libraries(tells_proto PUBLIC tells_result_proto gRPC::grpc++ PRIVATE tells_sanitize)
target_include_directories(tells_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET tells_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
protobuf_generate(TARGET tells_proto LANGUAGE grpc GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
