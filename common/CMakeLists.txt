# What the CLI and the worker share: how they connect to the coordinator.
add_library(tells_channel channel.cc)
target_include_directories(tells_channel PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tells_channel PUBLIC gRPC::grpc++ absl::statusor PRIVATE tells_train tells_warnings)

# What every program sets up first in main().
add_library(tells_runtime runtime.cc)
target_include_directories(tells_runtime PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tells_runtime PRIVATE absl::synchronization tells_warnings)
