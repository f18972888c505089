# Fuzz targets of every parser of outside input. With TELLS_BUILD_FUZZ (clang, and
# TELLS_SANITIZE=fuzzer-no-link,address,undefined) they are libFuzzer programs
# (tests/fuzz/run.sh runs each for a while); otherwise each is replayed by ctest over its
# seeds (corpus/NAME) and the inputs that once crashed it (crashes/NAME).
set(TELLS_FUZZ_TARGETS fuzz_sweep fuzz_map fuzz_job fuzz_result fuzz_auth)
set(fuzz_sweep_libs tells_server)
set(fuzz_map_libs tells_game)
set(fuzz_job_libs tells_job)
set(fuzz_result_libs tells_server tells_proto)
set(fuzz_auth_libs tells_server)
foreach(t ${TELLS_FUZZ_TARGETS})
  if(TELLS_BUILD_FUZZ)
    add_executable(${t} ${t}.cc)
    target_link_options(${t} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${t} ${t}.cc replay_main.cc)
    add_test(NAME Fuzz.${t}.Replay
             COMMAND ${t} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t} ${CMAKE_CURRENT_SOURCE_DIR}/crashes/${t})
  endif()
  target_include_directories(${t} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${t} PRIVATE ${${t}_libs} tells_options)
endforeach()
