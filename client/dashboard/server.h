// `tells dashboard`: the web application over a coordinator, served by cpp-httplib.
//
// A client of the coordinator like every `tells` command: it holds no database and
// calls the gRPC API with the token the browser signed in with (its Authorization
// header), or with its own (--token, TELLS_TOKEN) when the browser sends none: whoever
// reaches a dashboard started with a token has that token's rights, so it binds
// loopback unless told otherwise. The token is never in a URL and never logged.
//
// Every page is the one application at "/" (routes after "#"); /assets/* its files;
// /api/v1/* the JSON API (api.h) and two event streams (text/event-stream):
//   GET /api/v1/events                 the sweeps list, whenever it changes
//   GET /api/v1/sweeps/{sweep}/events  one sweep's summary, each second until it ends
// Responses carry a Content-Security-Policy that allows the dashboard's own scripts and
// styles only; POSTs must carry "X-Tells: 1" (a page of another site cannot send it).
#pragma once

#include <atomic>
#include <memory>
#include <string>

#include "client/connection.h"
#include "client/dashboard/executor.h"

namespace httplib {
class Server;
}

namespace tells::dashboard {

class Server {
 public:
  // `coordinator` must outlive the server.
  explicit Server(Connection& coordinator);
  ~Server();
  // Binds "HOST:PORT" (port 0: a free one). "" or why it cannot.
  std::string Bind(const std::string& listen);
  // The address it serves, as a URL ("http://127.0.0.1:8080/").
  std::string url() const { return url_; }
  // Serves until Stop (from another thread or a signal's watcher).
  void Serve();
  void Stop();

 private:
  void Route();
  void RouteApi();  // the JSON calls, each computed on the executor

  Connection& coordinator_;
  Executor executor_;  // computes every API reply
  std::unique_ptr<httplib::Server> http_;
  std::atomic<bool> stopping_{false};
  std::string url_;
};

// `tells dashboard`: binds, prints the URL, serves until SIGINT or SIGTERM. Exit code.
int RunDashboard(Connection& c, const std::string& listen);

}  // namespace tells::dashboard
