# Integration tests: the real binaries on loopback with real SQLite files.
add_executable(service_test service_test.cc harness.cc)
target_include_directories(service_test PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(service_test PRIVATE GTest::gtest_main nlohmann_json::nlohmann_json SQLite::SQLite3 tells_client tells_proto tells_job tells_train tells_warnings)
target_compile_definitions(service_test PRIVATE
  TELLS_COORDINATOR_BIN="$<TARGET_FILE:tells-coordinator>"
  TELLS_WORKER_BIN="$<TARGET_FILE:tells-worker>"
  TELLS_CLI_BIN="$<TARGET_FILE:tells>")
add_dependencies(service_test tells-coordinator tells-worker tells)
gtest_discover_tests(service_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 180 LABELS integration)

add_executable(report_test report_test.cc harness.cc ${PROJECT_SOURCE_DIR}/client/process.cc)
target_include_directories(report_test PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(report_test PRIVATE GTest::gtest_main SQLite::SQLite3 tells_train tells_warnings)
target_compile_definitions(report_test PRIVATE
  TELLS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  TELLS_COORDINATOR_BIN="$<TARGET_FILE:tells-coordinator>"
  TELLS_WORKER_BIN="$<TARGET_FILE:tells-worker>"
  TELLS_CLI_BIN="$<TARGET_FILE:tells>")
add_dependencies(report_test tells-coordinator tells-worker tells)
gtest_discover_tests(report_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 LABELS integration)

add_executable(rpc_mutation_test rpc_mutation_test.cc harness.cc ${PROJECT_SOURCE_DIR}/client/process.cc)
target_include_directories(rpc_mutation_test PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(rpc_mutation_test PRIVATE GTest::gtest_main nlohmann_json::nlohmann_json SQLite::SQLite3 tells_proto tells_job tells_train tells_warnings)
target_compile_definitions(rpc_mutation_test PRIVATE
  TELLS_COORDINATOR_BIN="$<TARGET_FILE:tells-coordinator>"
  TELLS_WORKER_BIN="$<TARGET_FILE:tells-worker>"
  TELLS_CLI_BIN="$<TARGET_FILE:tells>")
add_dependencies(rpc_mutation_test tells-coordinator tells-worker tells)
gtest_discover_tests(rpc_mutation_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 LABELS integration)
