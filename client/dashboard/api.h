// The dashboard's JSON API (/api/v1/...): each call is one or a few calls to the
// coordinator with the caller's token, answered from the same code as the CLI's
// (`tells results`, `tells report`), so the browser never computes a number itself.
//
//   GET  /api/v1/sweeps                       every sweep: state, counts, progress, ETA
//   GET  /api/v1/sweeps/{sweep}               one sweep's summary
//   POST /api/v1/sweeps/{sweep}/cancel        cancel it (a client token's right)
//   GET  /api/v1/sweeps/{sweep}/results       what `tells results --format json` prints;
//        ?group_by=a,b (or "auto": role, regularizer, beta and what the sweep varies)
//        &format=csv for CSV
//   GET  /api/v1/sweeps/{sweep}/jobs/{job}    a job's row, and an Alice's Bobs and observers
//   GET  /api/v1/jobs/{job}/curves            what `tells curves --format json` prints
//   GET  /api/v1/sweeps/{sweep}/jobs/{job}/policy  `tells policy --format json` and Figure 1's
//                                             view of it (the cells' colours, the walls)
//   GET  /api/v1/workers                      every worker the coordinator tracks
//   GET  /api/v1/report?sweeps=a,b            the report's claims, figures 2-4's series
// {sweep} is an id or a name, as on the command line. Errors are {"error": message}
// with the HTTP status of the coordinator's answer (404 unknown, 400 bad input, 401/403
// token, 503 coordinator unreachable).
#pragma once

#include <functional>
#include <map>
#include <ostream>
#include <string>

#include "client/connection.h"
#include "nlohmann/json.hpp"

namespace tells::dashboard {

// JSON replies name their charset. (It also keeps cpp-httplib, which compresses an exact
// "application/json" with brotli at its highest quality, from spending ~1 s and hundreds
// of MB on a sweep's results.)
inline constexpr const char* kJsonType = "application/json; charset=utf-8";

struct Reply {
  int status = 200;
  std::string content_type = kJsonType;
  std::string body;
  // When set, the body is what this writes, written as it is sent (a sweep's results are
  // MBs that need not be held).
  std::function<void(std::ostream&)> stream;
};

// A 200 reply of this JSON (texts a user typed as they are, invalid UTF-8 replaced).
Reply JsonReply(const nlohmann::ordered_json& j);
// A reply for a failed call to the coordinator.
Reply ErrorReply(const grpc::Status& st);
Reply ErrorReply(int status, const std::string& message);

// The query string's parameters; `path` is the request's path after /api/v1.
using Params = std::map<std::string, std::string>;

Reply ListSweeps(Connection& c);
Reply SweepSummary(Connection& c, const std::string& sweep);
Reply CancelSweep(Connection& c, const std::string& sweep);
Reply SweepResults(Connection& c, const std::string& sweep, const Params& params);
Reply JobRows(Connection& c, const std::string& sweep, int64_t job);
Reply JobCurves(Connection& c, int64_t job);
Reply JobPolicy(Connection& c, const std::string& sweep, int64_t job);
Reply ListWorkers(Connection& c);
Reply ReportData(Connection& c, const Params& params);

// A sweep's summary as the API gives it (the events stream sends the same objects).
std::string SweepJson(const v1::SweepSummary& s);

}  // namespace tells::dashboard
