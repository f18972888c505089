# The training library: games, Alice, Bob, exact evaluation. Links Eigen, absl's status
# types and OpenSSL's libcrypto (SHA-256) only (no gRPC, SQLite or logging) so it runs
# anywhere, including tests.
add_library(tells_train
  train/rng.cc
  train/game.cc
  train/maps.cc
  train/adam.cc
  train/alice_loss.cc
  train/alice.cc
  train/exact.cc
  train/bob_net.cc
  train/bob.cc
  train/curves.cc
  train/sha256.cc
  train/strings.cc
  train/info_estimate.cc)
target_include_directories(tells_train PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tells_train
  PUBLIC Eigen3::Eigen absl::status absl::statusor
  PRIVATE OpenSSL::Crypto tells_warnings tells_fp)
target_compile_options(tells_train PRIVATE -O3)
target_compile_definitions(tells_train PUBLIC EIGEN_MPL2_ONLY EIGEN_DONT_PARALLELIZE)

# Jobs as JSON documents: parse, validate, run, serialise.
add_library(tells_job job/job.cc job/result.cc)
target_include_directories(tells_job PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tells_job PUBLIC tells_train nlohmann_json::nlohmann_json PRIVATE tells_warnings)

# The daemon: leases jobs over gRPC and runs them with the training library.
add_library(tells_daemon daemon.cc)
target_link_libraries(tells_daemon PUBLIC tells_job tells_proto tells_channel PRIVATE tells_runtime tells_warnings)

add_executable(tells-worker main.cc)
target_link_libraries(tells-worker PRIVATE tells_daemon tells_runtime CLI11::CLI11 tells_warnings)
tells_program(tells-worker)
install(TARGETS tells-worker RUNTIME DESTINATION bin)
