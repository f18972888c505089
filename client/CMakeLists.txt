# The `tells` CLI: talks to a coordinator over gRPC; `tells local` runs a whole stack.
add_library(tells_client connection.cc commands.cc sweep_upload.cc fetch.cc queries.cc fields.cc names.cc results.cc results_print.cc tables.cc process.cc report.cc report_figures.cc report_summary.cc report_claims.cc report_observer.cc report_series.cc)
target_include_directories(tells_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tells_client PUBLIC tells_proto tells_net tells_job nlohmann_json::nlohmann_json yaml-cpp
                      PRIVATE tells_options)
set_source_files_properties(commands.cc PROPERTIES COMPILE_OPTIONS -Wno-dangling-pointer)

add_subdirectory(dashboard)

# `tells local` runs the stack and may serve the dashboard beside it: above both.
add_library(tells_local local.cc)
target_link_libraries(tells_local PUBLIC tells_dashboard PRIVATE tells_options)

add_executable(tells main.cc)
target_link_libraries(tells PRIVATE tells_local CLI11::CLI11 tells_options)
install(TARGETS tells RUNTIME DESTINATION bin)
