# Libraries every program shares. Arrows run one way: base <- game <- job; base <- net.
# None of them links the trainer (worker/train) or Eigen.

# The commit the build is configured from, for --version; reconfigured when HEAD moves.
set(TELLS_COMMIT unknown)
find_package(Git QUIET)
if(GIT_FOUND AND EXISTS ${PROJECT_SOURCE_DIR}/.git)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --short=12 HEAD
                  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                  OUTPUT_VARIABLE TELLS_COMMIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --git-path HEAD
                  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                  OUTPUT_VARIABLE git_head OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --symbolic-full-name HEAD
                  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                  OUTPUT_VARIABLE git_ref OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  foreach(f ${git_head} .git/${git_ref} .git/packed-refs)
    if(EXISTS ${PROJECT_SOURCE_DIR}/${f})
      set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/${f})
    endif()
  endforeach()
endif()
if(NOT TELLS_COMMIT)
  set(TELLS_COMMIT unknown)
endif()
configure_file(base/build_info.h.in ${CMAKE_CURRENT_BINARY_DIR}/base/build_info.h @ONLY)

# Strings (through fmt), SHA-256 and random secrets (through OpenSSL), files, UTF-8, status macros, versions.
add_library(tells_base base/strings.cc base/utf8.cc base/printable.cc base/sha256.cc base/secrets.cc base/files.cc base/process.cc
            base/version.cc)
target_include_directories(tells_base PUBLIC ${PROJECT_SOURCE_DIR} PRIVATE ${PROJECT_BINARY_DIR})
target_link_libraries(tells_base PUBLIC fmt::fmt absl::status absl::statusor
                      PRIVATE OpenSSL::Crypto absl::synchronization tells_options)

# The games as data and the exact evaluation of a frozen policy: what the trainer, the
# job schema and the report share. Compiled as the trainer is (tells_fp), so that exact
# metrics are the same bits wherever they are computed.
add_library(tells_game game/game.cc game/maps.cc game/distributions.cc game/exact.cc)
target_link_libraries(tells_game PUBLIC tells_base PRIVATE tells_options tells_fp)
target_compile_options(tells_game PRIVATE -O3)

# The job schema: parse, validate, normalise and key jobs (no training), and the result
# document's canonical form.
add_library(tells_job job/fields.cc job/metrics.cc job/policy.cc job/job.cc job/result.cc)
target_link_libraries(tells_job PUBLIC tells_game tells_result_proto nlohmann_json::nlohmann_json PRIVATE tells_options)

# How the CLI and the workers connect to the coordinator: plaintext or TLS credentials.
add_library(tells_net net/channel.cc)
target_link_libraries(tells_net PUBLIC gRPC::grpc++ tells_base PRIVATE OpenSSL::Crypto tells_options)
