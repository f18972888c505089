cmake_minimum_required(VERSION 3.25)
project(tells VERSION 0.1.0 LANGUAGES CXX)

# One build; no global flags. Every target opts into warnings through tells_options,
# and the numeric code opts into tells_fp (see below).
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TELLS_BUILD_TESTS "Build the test suites" ON)
option(TELLS_BUILD_BENCH "Build the benchmarks" ON)
option(TELLS_BUILD_FUZZ "Build the parsers' fuzz targets for libFuzzer (clang; tests/fuzz/run.sh)" OFF)
option(TELLS_STATIC_DEPS "Link gRPC, protobuf, abseil, OpenSSL, SQLite and yaml-cpp from their static archives (the container image does)" OFF)
set(TELLS_SANITIZE "" CACHE STRING "Build everything with these sanitizers, e.g. address,undefined (empty: none)")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(absl REQUIRED CONFIG)
find_package(nlohmann_json 3.11 REQUIRED CONFIG)
find_package(CLI11 REQUIRED CONFIG)
find_package(Protobuf REQUIRED MODULE)
find_package(gRPC REQUIRED CONFIG)
find_package(SQLite3 REQUIRED)
find_package(OpenSSL 3 REQUIRED COMPONENTS Crypto)
find_package(fmt REQUIRED CONFIG)
find_package(spdlog REQUIRED CONFIG)
find_package(yaml-cpp REQUIRED CONFIG)
if(TELLS_STATIC_DEPS)
  include(cmake/StaticDeps.cmake)
  tells_link_dependencies_statically()
endif()

# Flags every target of the project opts into (no global flags): tells_options gives
# warnings, and tells_sanitize (which generated code takes too) a checking build's
# sanitizers, never the default: they must reach every object and the link. Any
# sanitizer error aborts the program (and so fails its test).
add_library(tells_sanitize INTERFACE)
if(TELLS_SANITIZE)
  target_compile_options(tells_sanitize INTERFACE -fsanitize=${TELLS_SANITIZE} -fno-sanitize-recover=all
                                                  -fno-omit-frame-pointer)
  target_link_options(tells_sanitize INTERFACE -fsanitize=${TELLS_SANITIZE})
endif()
add_library(tells_options INTERFACE)
target_compile_options(tells_options INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)
target_link_libraries(tells_options INTERFACE tells_sanitize)

# Floating-point contract of the training code: results must be bit-identical for the
# same binary on any x86-64 machine. No FMA contraction (it would make the result depend
# on whether the compiler fused), no fast-math; -fno-math-errno only lets sqrt vectorise.
add_library(tells_fp INTERFACE)
target_compile_options(tells_fp INTERFACE -ffp-contract=off -fno-math-errno)

add_subdirectory(proto)
add_subdirectory(common)
add_subdirectory(worker)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(python)

if(TELLS_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
elseif(TELLS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED CONFIG)
  add_subdirectory(tests)
endif()
