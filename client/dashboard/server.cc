// `tells dashboard` (server.h): routes, headers and the token of each request.
#include "client/dashboard/server.h"

#include <httplib.h>
#include <signal.h>

#include <atomic>
#include <charconv>
#include <chrono>
#include <iostream>
#include <thread>

#include "client/dashboard/api.h"
#include "client/dashboard/assets.h"
#include "client/dashboard/events.h"
#include "client/dashboard/sink_stream.h"
#include "common/base/strings.h"

namespace tells::dashboard {
namespace {

// Event streams hold a thread each while a page is open: room for many tabs.
constexpr size_t kThreads = 32;
constexpr size_t kMaxRequestBytes = 64 << 10;  // the API takes no request bodies

const char* const kContentSecurityPolicy =
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
    "base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

void Send(httplib::Response& res, Reply r) {
  res.status = r.status;
  if (r.stream) {
    res.set_chunked_content_provider(
        r.content_type, [stream = std::move(r.stream)](size_t /*offset*/, httplib::DataSink& sink) {
          try {
            SinkStream out(sink);
            stream(out);
          } catch (const std::exception& e) {  // the status is sent: all it can do is stop
            std::cerr << "tells: dashboard: a reply failed while it was sent: " << e.what() << "\n";
            return false;
          }
          sink.done();
          return true;
        });
    return;
  }
  res.body = std::move(r.body);
  res.set_header("Content-Type", r.content_type);
}

// The browser's token when it sends one, else the dashboard's own.
Connection For(const Connection& base, const httplib::Request& req) {
  const std::string auth = req.get_header_value("Authorization");
  const std::string bearer = "Bearer ";
  if (auth.rfind(bearer, 0) == 0 && auth.size() > bearer.size())
    return base.WithToken(auth.substr(bearer.size()));
  return base.WithToken(base.token());
}

Params ParamsOf(const httplib::Request& req) {
  Params p;
  for (const auto& [k, v] : req.params) p[k] = v;
  return p;
}

// A job id from the URL, or 0.
int64_t JobId(const std::string& text) {
  int64_t id = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), id);
  return ec == std::errc() && end == text.data() + text.size() && id > 0 ? id : 0;
}

// "HOST:PORT" or "[V6]:PORT" -> host and port, or false.
bool SplitListen(const std::string& listen, std::string* host, int* port) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0) return false;
  *host = listen.substr(0, colon);
  if (host->size() > 2 && host->front() == '[' && host->back() == ']')
    *host = host->substr(1, host->size() - 2);
  const std::string p = listen.substr(colon + 1);
  const auto [end, ec] = std::from_chars(p.data(), p.data() + p.size(), *port);
  return ec == std::errc() && end == p.data() + p.size() && *port >= 0 && *port <= 65535;
}

std::string EscapeHtml(const std::string& text) {
  std::string out;
  for (char ch : text) {
    switch (ch) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += ch;
    }
  }
  return out;
}

std::string NotFoundPage(const std::string& what) {
  return Cat("<!doctype html><meta charset=utf-8><title>tells: not found</title><h1>Not found</h1><p>",
             EscapeHtml(what), "</p><p><a href=\"/\">The dashboard</a></p>\n");
}

// A reply about the job named in the URL, or 404 for a name that is not a job id.
Reply ForJob(const std::string& text, const std::function<Reply(int64_t)>& f) {
  const int64_t job = JobId(text);
  return job ? f(job) : ErrorReply(404, "no such job: " + text);
}

// One of the web application's files, revalidated by ETag (they change only with the
// program, so a page reloads them as 304s), or a 404 page.
void ServeAsset(const httplib::Request& req, httplib::Response& res) {
  const Asset* a = FindAsset(req.path == "/" ? "/index.html" : req.path);
  if (a == nullptr) {
    res.status = 404;
    res.set_content(NotFoundPage("There is no page " + req.path + " on this dashboard."),
                    "text/html; charset=utf-8");
    return;
  }
  const std::string etag = Cat("\"", std::hash<std::string_view>()(a->body), "\"");
  res.headers.erase("Cache-Control");
  res.set_header("Cache-Control", "no-cache");
  res.set_header("ETag", etag);
  if (req.get_header_value("If-None-Match") == etag) {
    res.status = 304;
    return;
  }
  res.set_content(a->body.data(), a->body.size(), std::string(a->content_type));
}

void SendException(const httplib::Request&, httplib::Response& res, const std::exception_ptr& ep) {
  std::string what = "unknown error";
  try {
    std::rethrow_exception(ep);
  } catch (const std::exception& e) {
    what = e.what();
  } catch (...) {
  }
  Send(res, ErrorReply(500, "the dashboard failed on this request: " + what));
}

std::atomic<bool> g_stop_requested{false};
void OnStopSignal(int /*sig*/) { g_stop_requested.store(true); }

}  // namespace

Server::Server(Connection& coordinator)
    : coordinator_(coordinator), http_(std::make_unique<httplib::Server>()) {
  http_->new_task_queue = [] { return new httplib::ThreadPool(kThreads); };
  http_->set_payload_max_length(kMaxRequestBytes);
  http_->set_default_headers({{"Content-Security-Policy", kContentSecurityPolicy},
                              {"X-Content-Type-Options", "nosniff"},
                              {"Referrer-Policy", "no-referrer"},
                              {"Cache-Control", "no-store"}});
  Route();
}

Server::~Server() { Stop(); }

void Server::Route() {
  RouteApi();
  http_->Post(R"(/api/v1/sweeps/([^/]+)/cancel)",
              [this](const httplib::Request& req, httplib::Response& res) {
                if (req.get_header_value("X-Tells") != "1") {
                  Send(res, ErrorReply(403, "a cancel must carry the header X-Tells: 1"));
                  return;
                }
                Connection c = For(coordinator_, req);
                Send(res, executor_.Run([&] { return CancelSweep(c, req.matches[1]); }));
              });
  http_->Get("/api/v1/events", [this](const httplib::Request& req, httplib::Response& res) {
    StreamSweeps(For(coordinator_, req), &stopping_, res);
  });
  http_->Get(R"(/api/v1/sweeps/([^/]+)/events)", [this](const httplib::Request& req, httplib::Response& res) {
    StreamSweep(For(coordinator_, req), req.matches[1], &stopping_, res);
  });
  http_->Get(R"(/api/.*)", [](const httplib::Request& req, httplib::Response& res) {
    Send(res, ErrorReply(404, "no such API path: " + req.path));
  });
  http_->Get(R"(/.*)", ServeAsset);
  http_->set_exception_handler(SendException);
}

void Server::RouteApi() {
  using Request = httplib::Request;
  auto get = [this](const char* pattern, std::function<Reply(Connection&, const Request&)> f) {
    http_->Get(pattern, [this, f](const Request& req, httplib::Response& res) {
      Connection c = For(coordinator_, req);
      Send(res, executor_.Run([&] { return f(c, req); }));
    });
  };
  get("/api/v1/sweeps", [](Connection& c, const Request&) { return ListSweeps(c); });
  get(R"(/api/v1/sweeps/([^/]+))",
      [](Connection& c, const Request& r) { return SweepSummary(c, r.matches[1]); });
  get(R"(/api/v1/sweeps/([^/]+)/results)",
      [](Connection& c, const Request& r) { return SweepResults(c, r.matches[1], ParamsOf(r)); });
  get(R"(/api/v1/sweeps/([^/]+)/jobs/([^/]+))", [](Connection& c, const Request& r) {
    return ForJob(r.matches[2], [&](int64_t job) { return JobRows(c, r.matches[1], job); });
  });
  get(R"(/api/v1/sweeps/([^/]+)/jobs/([^/]+)/policy)", [](Connection& c, const Request& r) {
    return ForJob(r.matches[2], [&](int64_t job) { return JobPolicy(c, r.matches[1], job); });
  });
  get(R"(/api/v1/jobs/([^/]+)/curves)", [](Connection& c, const Request& r) {
    return ForJob(r.matches[1], [&](int64_t job) { return JobCurves(c, job); });
  });
  get("/api/v1/workers", [](Connection& c, const Request&) { return ListWorkers(c); });
  get("/api/v1/report", [](Connection& c, const Request& r) { return ReportData(c, ParamsOf(r)); });
}

std::string Server::Bind(const std::string& listen) {
  std::string host;
  int port = 0;
  if (!SplitListen(listen, &host, &port)) return Cat("--listen: '", listen, "' is not HOST:PORT");
  if (port == 0) {
    port = http_->bind_to_any_port(host);
    if (port <= 0) return Cat("cannot listen on ", listen);
  } else if (!http_->bind_to_port(host, port)) {
    return Cat("cannot listen on ", listen, " (in use, or not an address of this machine)");
  }
  url_ = Cat("http://", host.find(':') != std::string::npos ? Cat("[", host, "]") : host, ":", port, "/");
  return "";
}

void Server::Serve() { http_->listen_after_bind(); }

void Server::Stop() {
  stopping_.store(true);
  if (http_->is_running()) http_->stop();
}

int RunDashboard(Connection& c, const std::string& listen) {
  Server server(c);
  if (const std::string why = server.Bind(listen); !why.empty()) {
    std::cerr << "tells: dashboard: " << why << "\n";
    return 2;
  }
  // A signal only sets a flag (the handler may do no more); a thread that polls it stops
  // the server.
  signal(SIGINT, OnStopSignal);
  signal(SIGTERM, OnStopSignal);
  std::atomic<bool> served{false};
  std::jthread watcher([&] {
    while (!served.load() && !g_stop_requested.load())
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    server.Stop();
  });
  std::cout << "tells dashboard: serving " << server.url() << " (Ctrl-C stops it)" << std::endl;
  server.Serve();
  served.store(true);
  return 0;
}

}  // namespace tells::dashboard
