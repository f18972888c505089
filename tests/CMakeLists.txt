add_subdirectory(unit)
add_subdirectory(fuzz)
include(GoogleTest)
add_subdirectory(integration)
add_subdirectory(deploy)
if(TELLS_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# The libraries' arrows run one way (tests/deps/check_layering.sh), and the page of job
# fields is what the schema says.
add_test(NAME Layering.IncludesAndLinksRunOneWay
         COMMAND bash ${PROJECT_SOURCE_DIR}/tests/deps/check_layering.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
add_test(NAME Docs.TheJobFieldsPageIsWhatTheSchemaSays
         COMMAND sh -c "$<TARGET_FILE:tells> fields --format markdown | diff -u ${PROJECT_SOURCE_DIR}/docs/job-fields.md -")

# The dashboard in headless Chromium (tests/browser/run.sh; exit 2: no Chromium or npm
# packages here, skipped).
add_test(NAME Browser.TheDashboardInHeadlessChromium
         COMMAND bash ${PROJECT_SOURCE_DIR}/tests/browser/run.sh ${PROJECT_BINARY_DIR})
set_tests_properties(Browser.TheDashboardInHeadlessChromium PROPERTIES SKIP_RETURN_CODE 2 TIMEOUT 300 LABELS integration)

# The Python client against a real coordinator, and gRPC reflection through a generic
# client of the reflection protocol (its stubs generated here).
if(TARGET tells_python)
  set(py ${CMAKE_CURRENT_BINARY_DIR}/python)
  add_custom_command(
    OUTPUT ${py}/reflection_pb2.py ${py}/reflection_pb2_grpc.py
    COMMAND ${CMAKE_COMMAND} -E make_directory ${py}
    COMMAND protobuf::protoc -I ${CMAKE_CURRENT_SOURCE_DIR}/python --python_out=${py} --grpc_python_out=${py}
            --plugin=protoc-gen-grpc_python=${TELLS_GRPC_PYTHON_PLUGIN} reflection.proto
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/reflection.proto
    VERBATIM)
  add_custom_target(tells_python_tests ALL DEPENDS ${py}/reflection_pb2.py tells_python)
  add_test(NAME Python.TheClientAgainstARealCoordinator
           COMMAND /usr/bin/python3 -m unittest discover -s ${CMAKE_CURRENT_SOURCE_DIR}/python -v)
  set_tests_properties(Python.TheClientAgainstARealCoordinator PROPERTIES
                       ENVIRONMENT TELLS_BUILD=${PROJECT_BINARY_DIR} TIMEOUT 300 LABELS integration)
endif()
