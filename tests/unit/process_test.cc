// Child processes of `tells local` (client/process.h): output into the log file, a
// program that cannot be started refused at once, and no child outliving the thread
// that started it.
#include "client/process.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <filesystem>
#include <string>
#include <thread>

#include "common/base/files.h"
#include "common/base/strings.h"

namespace tells {
namespace {

namespace fs = std::filesystem;

std::string TempPath(const std::string& name) {
  return (fs::temp_directory_path() / ("tells-process-" + std::to_string(getpid()) + "-" + name)).string();
}

TEST(Spawn, WritesTheChildsOutputToItsLogAndReportsItsExit) {
  const std::string log = TempPath("out.log");
  fs::remove(log);
  const pid_t pid = Spawn(
      {"/bin/sh", "-c", "echo out; echo err >&2; [ \"$(readlink /proc/$$/fd/0)\" = /dev/null ] && exit 3"},
      log);
  ASSERT_GT(pid, 0);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 3);  // its stdin is /dev/null
  const auto text = ReadFile(log);
  ASSERT_TRUE(text.ok());
  EXPECT_EQ(*text, "out\nerr\n");
  fs::remove(log);
}

TEST(Spawn, AProgramThatCannotBeStartedIsRefusedWithItsReason) {
  const std::string log = TempPath("missing.log");
  errno = 0;
  EXPECT_EQ(Spawn({"/nonexistent/tells-coordinator"}, log), -1);
  EXPECT_EQ(errno, ENOENT);
  // No child is left to reap.
  EXPECT_EQ(waitpid(-1, nullptr, WNOHANG), -1);
  EXPECT_EQ(errno, ECHILD);
  fs::remove(log);
}

TEST(Spawn, AChildGetsSigtermWhenTheThreadThatStartedItEnds) {
  const std::string log = TempPath("orphan.log");
  pid_t pid = -1;
  std::thread([&] { pid = Spawn({"/bin/sleep", "30"}, log); }).join();
  ASSERT_GT(pid, 0);
  int status = 0;
  bool exited = false;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (!(exited = Exited(pid, &status)) && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (!exited) {
    Stop(pid, 0);
    FAIL() << "the child outlived the thread that started it";
  }
  ASSERT_TRUE(WIFSIGNALED(status));
  EXPECT_EQ(WTERMSIG(status), SIGTERM);
  fs::remove(log);
}

}  // namespace
}  // namespace tells
