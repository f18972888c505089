#include "client/names.h"

namespace tells {

std::string_view Name(v1::Role r) {
  switch (r) {
    case v1::ROLE_ALICE:
      return "alice";
    case v1::ROLE_BOB:
      return "bob";
    case v1::ROLE_OBSERVER:
      return "observer";
    default:
      return "?";
  }
}

std::string_view Name(v1::JobState s) {
  switch (s) {
    case v1::JOB_STATE_BLOCKED:
      return "blocked";
    case v1::JOB_STATE_PENDING:
      return "pending";
    case v1::JOB_STATE_LEASED:
      return "running";
    case v1::JOB_STATE_DONE:
      return "done";
    case v1::JOB_STATE_FAILED:
      return "failed";
    case v1::JOB_STATE_CANCELLED:
      return "cancelled";
    default:
      return "?";
  }
}

std::string_view Name(v1::SweepState s) {
  switch (s) {
    case v1::SWEEP_STATE_RUNNING:
      return "running";
    case v1::SWEEP_STATE_CANCELLING:
      return "cancelling";
    case v1::SWEEP_STATE_DONE:
      return "done";
    case v1::SWEEP_STATE_FAILED:
      return "failed";
    case v1::SWEEP_STATE_CANCELLED:
      return "cancelled";
    default:
      return "?";
  }
}

std::string_view Name(v1::WorkerState s) {
  switch (s) {
    case v1::WORKER_STATE_ALIVE:
      return "alive";
    case v1::WORKER_STATE_LOST:
      return "lost";
    case v1::WORKER_STATE_GONE:
      return "gone";
    case v1::WORKER_STATE_FORGOTTEN:
      return "forgotten";
    case v1::WORKER_STATE_QUARANTINED:
      return "quarantined";
    default:
      return "?";
  }
}

}  // namespace tells
