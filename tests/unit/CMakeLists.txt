include(GoogleTest)
set(TELLS_UNIT_TESTS rng_test det_math_test game_test alice_loss_test exact_test alice_test bob_grad_test bob_test job_test)
foreach(t ${TELLS_UNIT_TESTS})
  add_executable(${t} ${t}.cc)
  target_link_libraries(${t} PRIVATE tells_job GTest::gtest_main tells_warnings)
  target_compile_definitions(${t} PRIVATE TELLS_TEST_DATA="${PROJECT_SOURCE_DIR}/tests/data"
                                          TELLS_WORKER_BIN="$<TARGET_FILE:tells-worker>")
  gtest_discover_tests(${t} DISCOVERY_TIMEOUT 60)
endforeach()
