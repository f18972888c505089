add_subdirectory(unit)
if(TELLS_BUILD_BENCH)
  add_subdirectory(bench)
endif()
