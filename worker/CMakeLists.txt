# The training library: Alice, Bob and their optimiser. Links Eigen, absl's status types
# and the games (no gRPC, SQLite or logging) so it runs anywhere, including tests.
add_library(tells_train
  train/rng.cc
  train/adam.cc
  train/alice_loss.cc
  train/alice.cc
  train/bob_net.cc
  train/bob.cc
  train/joint.cc
  train/observer.cc
  train/curves.cc
  train/info_estimate.cc)
target_link_libraries(tells_train
  PUBLIC tells_game Eigen3::Eigen absl::status absl::statusor
  PRIVATE tells_options tells_fp)
target_compile_options(tells_train PRIVATE -O3)
target_compile_definitions(tells_train PUBLIC EIGEN_MPL2_ONLY EIGEN_DONT_PARALLELIZE)

# A parsed job run by the trainer: its configs and its result document.
add_library(tells_job_run job/configs.cc job/run.cc)
target_link_libraries(tells_job_run PUBLIC tells_job tells_train PRIVATE tells_options)

# The daemon: leases jobs over gRPC and runs them with the training library.
add_library(tells_daemon worker_log.cc spool.cc job_queue.cc delivery.cc coordinator_link.cc daemon.cc)
target_link_libraries(tells_daemon PUBLIC tells_job_run tells_proto tells_net PRIVATE tells_options)

add_executable(tells-worker main.cc)
target_link_libraries(tells-worker PRIVATE tells_daemon CLI11::CLI11 tells_options)
install(TARGETS tells-worker RUNTIME DESTINATION bin)
