find_package(benchmark REQUIRED CONFIG)
add_executable(train_bench train_bench.cc)
target_link_libraries(train_bench PRIVATE tells_job benchmark::benchmark tells_warnings)
