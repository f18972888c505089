// What the kernel costs on this machine, for reading the service's figures (README
// "Speed"): the coordinator's CPU beside the jobs is much of it system calls, page faults
// and page-cache work, whose price depends on the machine (in a PVM guest like the one
// the figures come from, page-table changes go through the hypervisor), so figures from
// two machines compare only with these beside them. Each figure is the median of 5 runs.
//   build/tests/bench/machine_bench [DIR]   (DIR: where to write a scratch file; default /tmp)
#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

namespace {

constexpr size_t kPage = 4096;

double Seconds(const std::function<void()>& f) {
  const auto t = std::chrono::steady_clock::now();
  f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// Median over 5 runs of `f`, in microseconds per `per` operations.
double MedianUs(const std::function<void()>& f, double per) {
  std::array<double, 5> runs{};
  for (double& r : runs) r = 1e6 * Seconds(f) / per;
  std::sort(runs.begin(), runs.end());
  return runs[2];
}

}  // namespace

int main(int argc, char** argv) {
  const std::string dir = argc > 1 ? argv[1] : "/tmp";
  constexpr size_t kRegion = 64u << 20;
  constexpr double kPages = static_cast<double>(kRegion) / kPage;

  // A first touch of anonymous memory: one page fault a page.
  const double fault = MedianUs(
      [&] {
        void* m = mmap(nullptr, kRegion, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        if (m == MAP_FAILED) return;
        auto* p = static_cast<volatile char*>(m);
        for (size_t i = 0; i < kRegion; i += kPage) p[i] = 1;
        munmap(m, kRegion);
      },
      kPages);
  // The same pages mapped in by one call (what common/runtime.cc does for a heap's top);
  // -1 where the kernel lacks MADV_POPULATE_WRITE (Linux 5.14).
  bool populated = true;
  const double populate = MedianUs(
      [&] {
        void* m = mmap(nullptr, kRegion, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        if (m == MAP_FAILED) return;
        if (madvise(m, kRegion, 23 /* MADV_POPULATE_WRITE */) != 0) populated = false;
        munmap(m, kRegion);
      },
      kPages);
  // The cheapest system call there is.
  constexpr int kCalls = 200000;
  const double call = MedianUs(
      [] {
        for (int i = 0; i < kCalls; ++i) (void)getppid();
      },
      kCalls);

  const std::string path = dir + "/tells-machine-bench-" + std::to_string(getpid());
  const int fd = open(path.c_str(), O_RDWR | O_CREAT | O_TRUNC, 0600);
  if (fd < 0) {
    std::perror(path.c_str());
    return 1;
  }
  std::vector<char> buf(1u << 20, 'x');
  constexpr size_t kFile = 64u << 20;
  constexpr double kFilePages = static_cast<double>(kFile) / kPage;
  // Writing new pages of a file (the page cache grows: a database file that grows, a WAL's
  // first pass), in 1 MiB calls, against rewriting pages the page cache holds already.
  auto write_file = [&] {
    for (size_t off = 0; off < kFile; off += buf.size()) {
      if (pwrite(fd, buf.data(), buf.size(), static_cast<off_t>(off)) < 0) return;
    }
  };
  const double grow = MedianUs(
      [&] {
        if (ftruncate(fd, 0) != 0) return;
        write_file();
      },
      kFilePages);
  // The same into a file of its own each time, with its page cache dropped as it is
  // removed (so the pages come from wherever the kernel has them, as for a new database).
  int n = 0;
  const double grow_new = MedianUs(
      [&] {
        const std::string other = path + "-" + std::to_string(n++);
        const int g = open(other.c_str(), O_RDWR | O_CREAT | O_TRUNC, 0600);
        if (g < 0) return;
        for (size_t off = 0; off < kFile; off += buf.size()) {
          if (pwrite(g, buf.data(), buf.size(), static_cast<off_t>(off)) < 0) break;
        }
        close(g);
        unlink(other.c_str());
      },
      kFilePages);
  write_file();
  const double rewrite = MedianUs(write_file, kFilePages);
  const double read = MedianUs(
      [&] {
        for (size_t off = 0; off < kFile; off += buf.size()) {
          if (pread(fd, buf.data(), buf.size(), static_cast<off_t>(off)) < 0) return;
        }
      },
      kFilePages);
  // One page a call, as SQLite's own VFS writes a WAL frame or a checkpoint's page.
  constexpr int kSmall = 4096;
  const double small = MedianUs(
      [&] {
        for (int i = 0; i < kSmall; ++i) {
          if (pwrite(fd, buf.data(), kPage, static_cast<off_t>(i) * static_cast<off_t>(kPage)) < 0) return;
        }
      },
      kSmall);
  // Space for new pages of a file reserved by one call, as the WAL VFS does before a
  // checkpoint grows the database (instead of writing zeros there first).
  const double allocate = MedianUs(
      [&] {
        if (ftruncate(fd, 0) != 0 || fallocate(fd, 0, 0, static_cast<off_t>(kFile)) != 0) return;
      },
      kFilePages);
  const double copy = MedianUs(
      [&] {
        std::vector<char> to(buf.size());
        for (int i = 0; i < 64; ++i) std::memcpy(to.data(), buf.data(), buf.size());
      },
      64.0 * static_cast<double>(buf.size()) / kPage);
  close(fd);
  unlink(path.c_str());

  std::printf("page fault (first touch of anonymous memory)  %7.2f us a page\n", fault);
  std::printf("the same pages mapped in by one madvise        %7.2f us a page\n",
              populated ? populate : -1.0);
  std::printf("system call (getppid)                         %7.2f us\n", call);
  std::printf("pwrite of one cached page                     %7.2f us a call\n", small);
  std::printf("pwrite growing a file (1 MiB calls)           %7.2f us a page\n", grow);
  std::printf("pwrite filling a new file (1 MiB calls)       %7.2f us a page\n", grow_new);
  std::printf("pwrite over cached pages (1 MiB calls)        %7.2f us a page\n", rewrite);
  std::printf("pread of cached pages (1 MiB calls)           %7.2f us a page\n", read);
  std::printf("fallocate of a file's new pages (one call)     %7.2f us a page\n", allocate);
  std::printf("memcpy                                        %7.2f us a page\n", copy);
  return 0;
}
