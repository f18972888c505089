# The coordinator: sweep expansion, scheduler, store, RPC layer.
add_library(tells_server sweep.cc yaml_values.cc seed_splice.cc checked_result.cc lease_policy.cc scheduler.cc scheduler_sweeps.cc scheduler_leases.cc scheduler_results.cc scheduler_verify.cc scheduler_workers.cc sqlite_util.cc sqlite_schema.cc sqlite_checkpointer.cc sqlite_store.cc sqlite_reads.cc memory_store.cc auth.cc)
target_include_directories(tells_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tells_server PUBLIC tells_job yaml-cpp SQLite::SQLite3 PRIVATE tells_options)

add_library(tells_rpc rpc_util.cc service_hub.cc parked_calls.cc completion_writer.cc tells_service.cc worker_service.cc log_sink.cc)
target_link_libraries(tells_rpc PUBLIC tells_server tells_proto spdlog::spdlog PRIVATE tells_options)

add_executable(tells-coordinator main.cc)
target_link_libraries(tells-coordinator PRIVATE tells_rpc gRPC::grpc++_reflection CLI11::CLI11 tells_options)
install(TARGETS tells-coordinator RUNTIME DESTINATION bin)
# yaml-cpp 0.7's node/impl.h trips GCC 12's -Wdangling-pointer when instantiated.
set_source_files_properties(sweep.cc yaml_values.cc PROPERTIES COMPILE_OPTIONS -Wno-dangling-pointer)
