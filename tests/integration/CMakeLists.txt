# Integration tests: the real binaries on loopback with real SQLite files. Each is built
# after the programs it starts and told where they are.
function(tells_integration_test name timeout)
  add_executable(${name} ${name}.cc harness.cc)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE GTest::gtest_main SQLite::SQLite3 tells_options)
  target_compile_definitions(${name} PRIVATE
    TELLS_COORDINATOR_BIN="$<TARGET_FILE:tells-coordinator>"
    TELLS_WORKER_BIN="$<TARGET_FILE:tells-worker>"
    TELLS_CLI_BIN="$<TARGET_FILE:tells>")
  add_dependencies(${name} tells-coordinator tells-worker tells)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${timeout} LABELS integration)
endfunction()

foreach(name service_test results_fetch_test delivery_test worker_lifecycle_test trust_test tls_test observer_service_test)
  tells_integration_test(${name} 180)
  target_link_libraries(${name} PRIVATE nlohmann_json::nlohmann_json tells_client tells_proto tells_job_run)
endforeach()

# These two take the harness's process helpers from client/process.cc, not tells_client.
tells_integration_test(report_test 300)
target_sources(report_test PRIVATE ${PROJECT_SOURCE_DIR}/client/process.cc)
target_link_libraries(report_test PRIVATE tells_base)
target_compile_definitions(report_test PRIVATE TELLS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

tells_integration_test(rpc_mutation_test 300)
target_sources(rpc_mutation_test PRIVATE ${PROJECT_SOURCE_DIR}/client/process.cc)
target_link_libraries(rpc_mutation_test PRIVATE nlohmann_json::nlohmann_json tells_proto tells_job_run)

# The dashboard's API through an HTTP client (Debian's cpp-httplib, as the dashboard).
tells_integration_test(dashboard_test 300)
target_sources(dashboard_test PRIVATE ${PROJECT_SOURCE_DIR}/client/process.cc)
target_link_libraries(dashboard_test PRIVATE nlohmann_json::nlohmann_json tells_base PkgConfig::HTTPLIB)
target_compile_definitions(dashboard_test PRIVATE TELLS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
