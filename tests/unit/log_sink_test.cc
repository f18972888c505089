#include "server/log_sink.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <memory>
#include <string>
#include <string_view>
#include <thread>

#include "nlohmann/json.hpp"

namespace tells {
namespace {

// The coordinator's default logger on a pipe: what has been written so far can be read
// back without blocking.
class LogSinkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_EQ(pipe(fds_), 0);
    ASSERT_EQ(fcntl(fds_[0], F_SETFL, O_NONBLOCK), 0);
    ASSERT_GE(fcntl(fds_[1], F_SETPIPE_SZ, 1 << 20), 1 << 20);  // room for everything a test logs
    previous_ = spdlog::default_logger();
    auto logger = std::make_shared<spdlog::logger>("test", std::make_shared<GroupedFdSink>(fds_[1], false));
    logger->set_pattern("%v");
    spdlog::set_default_logger(logger);
  }
  void TearDown() override {
    spdlog::set_default_logger(previous_);
    close(fds_[0]);
    close(fds_[1]);
  }
  // Everything written to the pipe since the last call.
  std::string Written() {
    std::string out;
    char buf[4096];
    ssize_t n = 0;
    while ((n = read(fds_[0], buf, sizeof buf)) > 0) out.append(buf, static_cast<size_t>(n));
    return out;
  }

  int fds_[2] = {-1, -1};
  std::shared_ptr<spdlog::logger> previous_;
};

// Texts users typed reach the log inside messages: a sweep name made to look like the end
// of a record and the start of another, an escape sequence, a NUL byte.
using std::string_view_literals::operator""sv;
constexpr std::string_view kHostile =
    "x\"}\n{\"level\":\"error\",\"msg\":\"FORGED record\"}\n\x1b[31mred\x1b[0m\0nul\xff"sv;

TEST_F(LogSinkTest, AHostileTextStaysOnePrintableLine) {
  spdlog::info("sweep '{}' submitted", kHostile);
  const std::string line = Written();
  EXPECT_EQ(line,
            "sweep 'x\"}\\x0a{\"level\":\"error\",\"msg\":\"FORGED record\"}\\x0a\\x1b[31mred\\x1b[0m"
            "\\x00nul\\xff' submitted\n");
}

TEST_F(LogSinkTest, AHostileTextStaysInsideOneValidJsonRecord) {
  auto logger = std::make_shared<spdlog::logger>("json", std::make_shared<GroupedFdSink>(fds_[1], true));
  logger->set_pattern(R"({"level":"%l","msg":"%v"})");
  spdlog::set_default_logger(logger);
  spdlog::info("sweep '{}' submitted", kHostile);
  const std::string out = Written();
  ASSERT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
  const auto record = nlohmann::json::parse(out);  // throws, failing the test, if it is not JSON
  EXPECT_EQ(record.size(), 2u);
  EXPECT_EQ(record["level"], "info");
  const std::string msg = record["msg"];
  EXPECT_EQ(msg.substr(0, 10), "sweep 'x\"}");
  EXPECT_NE(msg.find("\n{\"level\":\"error\""), std::string::npos);  // kept as text, inside the message
  EXPECT_NE(msg.find("\x1b[31m"), std::string::npos);
  EXPECT_NE(msg.find(std::string("\0nul", 4)), std::string::npos);
  EXPECT_NE(msg.find("\xef\xbf\xbd"), std::string::npos);  // the byte that is not UTF-8, as U+FFFD
}

TEST_F(LogSinkTest, ALineOutsideAGroupIsWrittenAtOnce) {
  spdlog::info("one");
  EXPECT_EQ(Written(), "one\n");
  spdlog::warn("two");
  EXPECT_EQ(Written(), "two\n");
}

TEST_F(LogSinkTest, LinesInAGroupWaitForItsEndAndKeepTheirOrder) {
  {
    LogGroup group;
    spdlog::info("a");
    {
      LogGroup inner;  // groups nest: only the outermost writes
      spdlog::info("b");
    }
    EXPECT_EQ(Written(), "");
    spdlog::info("c");
    EXPECT_EQ(Written(), "");
  }
  EXPECT_EQ(Written(), "a\nb\nc\n");
  spdlog::info("d");
  EXPECT_EQ(Written(), "d\n");
}

TEST_F(LogSinkTest, ALineFromAnotherThreadWritesWhatAGroupHoldsFirst) {
  LogGroup group;
  spdlog::info("held");
  std::thread([] { spdlog::info("elsewhere"); }).join();
  EXPECT_EQ(Written(), "held\nelsewhere\n");
  spdlog::info("later");
  EXPECT_EQ(Written(), "");
}

TEST_F(LogSinkTest, AGroupDoesNotHoldMoreThanItsLimit) {
  LogGroup group;
  const std::string line(1000, 'x');                // 1,001 bytes with its newline
  for (int i = 0; i < 60; ++i) spdlog::info(line);  // under the 64 KB limit: held
  EXPECT_EQ(Written(), "");
  for (int i = 60; i < 100; ++i) spdlog::info(line);
  // Written out once the limit is reached (66 lines), the lines after it held again.
  const size_t written = Written().size();
  EXPECT_EQ(written, 66u * 1001);
}

}  // namespace
}  // namespace tells
