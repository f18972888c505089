// The dashboard's event streams (events.h).
#include "client/dashboard/events.h"

#include <httplib.h>

#include <chrono>
#include <memory>
#include <thread>

#include "client/commands.h"
#include "client/dashboard/api.h"
#include "common/base/strings.h"

namespace tells::dashboard {
namespace {

using std::chrono::milliseconds;

// A page that hears nothing for this long sees a comment: proxies keep the stream open.
constexpr int kKeepAliveEvery = 15;  // polls

bool WriteEvent(httplib::DataSink& sink, const std::string& event, const std::string& data) {
  const std::string text = Cat("event: ", event, "\ndata: ", data, "\n\n");
  return sink.write(text.data(), text.size());
}

// Sleeps about a second, less if the dashboard is stopping.
void Pause(const std::atomic<bool>* stopping) {
  for (int i = 0; i < 10 && !stopping->load(); ++i) std::this_thread::sleep_for(milliseconds(100));
}

void StartStream(httplib::Response& res) {
  res.set_header("X-Accel-Buffering", "no");  // a proxy in front must not hold events back
}

}  // namespace

void StreamSweeps(Connection c, const std::atomic<bool>* stopping, httplib::Response& res) {
  struct State {
    explicit State(Connection conn) : c(std::move(conn)) {}
    Connection c;
    std::string last;
    int quiet = 0;
  };
  auto state = std::make_shared<State>(std::move(c));
  StartStream(res);
  res.set_chunked_content_provider("text/event-stream", [state, stopping](size_t, httplib::DataSink& sink) {
    if (stopping->load()) {
      sink.done();
      return true;
    }
    const Reply r = ListSweeps(state->c);
    bool ok = true;
    if (r.body != state->last) {
      ok = WriteEvent(sink, r.status == 200 ? "sweeps" : "error", r.body);
      state->last = r.body;
      state->quiet = 0;
    } else if (++state->quiet >= kKeepAliveEvery) {
      ok = sink.write(": keep-alive\n\n", 14);
      state->quiet = 0;
    }
    if (ok) Pause(stopping);
    return ok;
  });
}

void StreamSweep(Connection c, const std::string& sweep, const std::atomic<bool>* stopping,
                 httplib::Response& res) {
  struct State {
    explicit State(Connection conn) : c(std::move(conn)) {}
    Connection c;
    std::unique_ptr<grpc::ClientContext> ctx;
    std::unique_ptr<grpc::ClientReader<v1::SweepSummary>> reader;
    bool finished = false;
  };
  auto state = std::make_shared<State>(std::move(c));
  StartStream(res);
  auto provider = [state, sweep, stopping](size_t, httplib::DataSink& sink) {
    if (state->reader == nullptr) {
      v1::WatchRequest req;
      *req.mutable_sweep() = ParseSweepRef(sweep);
      req.set_interval_ms(1000);
      state->ctx = state->c.Context(7 * 24 * 3600);
      state->reader = state->c.stub().Watch(state->ctx.get(), req);
    }
    v1::SweepSummary s;
    if (!stopping->load() && state->reader->Read(&s)) return WriteEvent(sink, "sweep", SweepJson(s));
    if (stopping->load()) state->ctx->TryCancel();
    while (state->reader->Read(&s)) {
    }
    const grpc::Status st = state->reader->Finish();
    state->finished = true;
    const bool ok = st.ok() ? WriteEvent(sink, "end", "{}") : WriteEvent(sink, "error", ErrorReply(st).body);
    if (ok) sink.done();
    return ok;
  };
  // A page that goes away mid-watch cancels the call, and the call is finished.
  auto release = [state](bool) {
    if (state->reader == nullptr || state->finished) return;
    state->ctx->TryCancel();
    v1::SweepSummary s;
    while (state->reader->Read(&s)) {
    }
    (void)state->reader->Finish();
  };
  res.set_chunked_content_provider("text/event-stream", provider, release);
}

}  // namespace tells::dashboard
