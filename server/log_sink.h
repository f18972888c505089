// The coordinator's log sink: spdlog's stderr sink writes every line with a write(2) of
// its own, and the coordinator logs a line per state change, two or more per job. On the
// virtual machines tells runs on a system call costs a few microseconds, so lines that
// come in a burst (a group of completions, the jobs of one lease) are written together.
//
// A line logged inside a LogGroup is held until the outermost group on its thread ends;
// a line logged outside any group is written at once, together with whatever other
// threads' groups hold, so the file keeps the order the lines were logged in. Nothing
// waits on a timer: a held line is late by the work of its group and no more.
//
// Messages hold texts users typed (names, errors quoted from their files): each is
// escaped as it is written, so that a line stays one line, and one valid JSON record
// with `json`, whatever such a text holds.
#pragma once

#include <spdlog/sinks/base_sink.h>

#include <mutex>

namespace tells {

class GroupedFdSink final : public spdlog::sinks::base_sink<std::mutex> {
 public:
  // `json`: the pattern puts the message inside a JSON string.
  GroupedFdSink(int fd, bool json) : fd_(fd), json_(json) {}

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override;
  void flush_() override;

 private:
  void WriteHeld();  // under mutex_

  int fd_;
  bool json_;
  spdlog::memory_buf_t held_;
};

// Holds the lines logged on this thread until it ends (groups nest), then flushes the
// default logger.
class LogGroup {
 public:
  LogGroup();
  ~LogGroup();
  LogGroup(const LogGroup&) = delete;
  LogGroup& operator=(const LogGroup&) = delete;
};

}  // namespace tells
