// An ostream onto cpp-httplib's DataSink that writes in blocks: the sink's own stream
// sends every write as a chunk of its own, and a sweep's results are many small writes.
#pragma once

#include <array>
#include <ostream>
#include <streambuf>

#include <httplib.h>

namespace tells::dashboard {

class SinkStream : public std::ostream {
 public:
  explicit SinkStream(httplib::DataSink& sink) : std::ostream(&buffer_), buffer_(sink) {}
  ~SinkStream() override { flush(); }

 private:
  class Buffer : public std::streambuf {
   public:
    explicit Buffer(httplib::DataSink& sink) : sink_(sink) {
      setp(block_.data(), block_.data() + block_.size());
    }

   protected:
    int_type overflow(int_type c) override {
      if (sync() != 0) return traits_type::eof();
      if (!traits_type::eq_int_type(c, traits_type::eof())) sputc(traits_type::to_char_type(c));
      return traits_type::not_eof(c);
    }
    // Sends what is buffered; -1 once the client has gone (the rest is not sent).
    int sync() override {
      const auto n = static_cast<size_t>(pptr() - pbase());
      setp(block_.data(), block_.data() + block_.size());
      if (n == 0) return 0;
      return sink_.write(block_.data(), n) ? 0 : -1;
    }

   private:
    httplib::DataSink& sink_;
    std::array<char, 64 << 10> block_;
  };
  Buffer buffer_;
};

}  // namespace tells::dashboard
