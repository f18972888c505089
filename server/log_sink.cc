#include "server/log_sink.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cerrno>

#include "common/base/printable.h"

namespace tells {
namespace {

thread_local int t_group_depth = 0;
constexpr size_t kMaxHeld = 64 << 10;  // written out even inside a group beyond this

}  // namespace

void GroupedFdSink::sink_it_(const spdlog::details::log_msg& msg) {
  const std::string_view text(msg.payload.data(), msg.payload.size());
  const std::string escaped = json_ ? JsonStringBody(text) : Printable(text);
  spdlog::details::log_msg safe = msg;
  safe.payload = spdlog::string_view_t(escaped.data(), escaped.size());
  formatter_->format(safe, held_);
  if (t_group_depth == 0 || held_.size() >= kMaxHeld) WriteHeld();
}

void GroupedFdSink::flush_() { WriteHeld(); }

void GroupedFdSink::WriteHeld() {
  const char* p = held_.data();
  size_t left = held_.size();
  while (left > 0) {
    const ssize_t n = ::write(fd_, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // as stdio would: the lines are lost, the program goes on
    p += n;
    left -= static_cast<size_t>(n);
  }
  held_.clear();
}

LogGroup::LogGroup() { ++t_group_depth; }

LogGroup::~LogGroup() {
  if (--t_group_depth == 0) spdlog::default_logger_raw()->flush();
}

}  // namespace tells
