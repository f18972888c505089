cmake_minimum_required(VERSION 3.25)
project(tells VERSION 0.1.0 LANGUAGES CXX)

# One build; no global flags. Every target opts into warnings through tells_warnings,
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
option(TELLS_STATIC_DEPS "Link gRPC, protobuf, abseil, OpenSSL, SQLite and yaml-cpp from their static archives" ON)
set(TELLS_SANITIZE "" CACHE STRING "Build everything with these sanitizers, e.g. address,undefined (empty: none)")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(absl REQUIRED CONFIG)
find_package(nlohmann_json 3.11 REQUIRED CONFIG)
find_package(CLI11 REQUIRED CONFIG)
find_package(Protobuf REQUIRED MODULE)
find_package(gRPC REQUIRED CONFIG)
find_package(SQLite3 REQUIRED)
find_package(OpenSSL 3 REQUIRED COMPONENTS Crypto)
find_package(spdlog REQUIRED CONFIG)
find_package(yaml-cpp REQUIRED CONFIG)
if(TELLS_STATIC_DEPS)
  include(cmake/StaticDeps.cmake)
  tells_link_dependencies_statically()
  # The programs stay position-independent (ASLR); packed relative relocations make
  # their start touch fewer pages where the linker and glibc support them.
  include(CheckLinkerFlag)
  check_linker_flag(CXX "LINKER:-z,pack-relative-relocs" TELLS_HAVE_RELR)
  if(TELLS_HAVE_RELR)
    add_link_options("LINKER:-z,pack-relative-relocs")
  endif()
  # spdlog and fmt have no archive: compiled into the coordinator from their headers
  # instead (the same sources), so that no shared C++ library is left beside the C++
  # runtime, which tells_program() then links in too.
  find_package(fmt CONFIG)
  if(TARGET spdlog::spdlog_header_only AND TARGET fmt::fmt-header-only)
    set_target_properties(spdlog::spdlog_header_only PROPERTIES
      INTERFACE_LINK_LIBRARIES "Threads::Threads;fmt::fmt-header-only")
    add_library(tells_spdlog ALIAS spdlog::spdlog_header_only)
    set(TELLS_STATIC_CXX_RUNTIME ON)
  endif()
endif()
if(NOT TARGET tells_spdlog)
  add_library(tells_spdlog ALIAS spdlog::spdlog)
endif()

# tells_program(TARGET): one of the three programs. With the static dependencies they
# also link the C++ runtime in (GCC's runtime library exception allows it): with no
# shared C++ library left, the dynamic loader resolves ~6,000 fewer symbols at every
# start (libstdc++'s own relocations and the programs' references into it), ~1.5-3 ms a
# program on the machine the README's figures come from. Not in a sanitizer build, whose
# runtimes expect the shared one, and not where spdlog stays shared (two copies of the
# runtime in one process).
function(tells_program target)
  if(TELLS_STATIC_CXX_RUNTIME AND NOT TELLS_SANITIZE)
    target_link_options(${target} PRIVATE -static-libstdc++ -static-libgcc)
  endif()
endfunction()

# A checking build, never the default: the sanitizers must reach every object and the
# link, so this one opt-in is the exception to "no global flags". Any error aborts the
# program (and so fails its test) instead of printing and going on.
if(TELLS_SANITIZE)
  add_compile_options(-fsanitize=${TELLS_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${TELLS_SANITIZE})
endif()

add_library(tells_warnings INTERFACE)
target_compile_options(tells_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)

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

if(TELLS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED CONFIG)
  add_subdirectory(tests)
endif()
