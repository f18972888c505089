// The dashboard's event streams (server.h): server-sent events fed by the coordinator,
// one thread each while the page is open; they end when the page goes or `stopping` is
// set. A failed call is an "error" event ({"error": message}), not a closed stream.
#pragma once

#include <atomic>
#include <string>

#include "client/connection.h"

namespace httplib {
struct Response;
}

namespace tells::dashboard {

// "sweeps" events: the list (as GET /api/v1/sweeps gives it) whenever it changes,
// polled each second.
void StreamSweeps(Connection c, const std::atomic<bool>* stopping, httplib::Response& res);
// "sweep" events: the sweep's summary from the coordinator's Watch, each second until
// the sweep ends ("end" event).
void StreamSweep(Connection c, const std::string& sweep, const std::atomic<bool>* stopping,
                 httplib::Response& res);

}  // namespace tells::dashboard
