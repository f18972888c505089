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
