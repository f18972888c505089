// The worker's log: one line per event on stderr, "YYYY-MM-DD HH:MM:SS.mmm tells-worker MESSAGE".
#pragma once

#include <string>

namespace tells {

// A log line (with its newline), to write at once or with others.
std::string LogLine(const std::string& msg);
// Writes lines in one write (stderr is unbuffered): a burst known at once goes together.
void WriteLog(const std::string& lines);
inline void Log(const std::string& msg) { WriteLog(LogLine(msg)); }

}  // namespace tells
