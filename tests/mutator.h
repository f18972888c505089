// Seeded damage to text, for the mutation tests (tests/unit/mutation_test.cc and
// tests/integration/rpc_mutation_test.cc).
#pragma once

#include <cstdint>
#include <cstdlib>
#include <random>
#include <string>
#include <string_view>
#include <vector>

namespace tells::testing {

// TELLS_MUTATION_ROUNDS if set to a positive number (a longer search), else `fallback`.
inline int MutationRounds(int fallback) {
  const char* env = std::getenv("TELLS_MUTATION_ROUNDS");
  return env != nullptr && std::atoi(env) > 0 ? std::atoi(env) : fallback;
}

// Damages text the ways that reach a reader's corners: bytes swapped for JSON's and
// YAML's punctuation, digits, UTF-8 lead and continuation bytes or any byte; tokens put
// in (escapes, surrogates, overlong and out-of-range UTF-8, numbers at their limits);
// ranges deleted or repeated; the end cut off.
class Mutator {
 public:
  explicit Mutator(uint64_t seed) : rng_(seed) {}

  std::string Mutate(std::string s) {
    const int n = 1 + Below(3);
    for (int i = 0; i < n; ++i) MutateOnce(s);
    return s;
  }

 private:
  size_t Below(size_t n) { return n == 0 ? 0 : std::uniform_int_distribution<size_t>(0, n - 1)(rng_); }

  void MutateOnce(std::string& s) {
    static constexpr std::string_view kBytes =
        "{}[]\",:\\ -+.0123456789eEtrufalsn\n\t#&*!|>'?%@"
        "\xc2\x80\xbf\xc3\xdf\xe0\xed\xef\xf0\xf4\xf5\xff";
    static const std::vector<std::string> kTokens = {"\\u",
                                                     "\\ud800",
                                                     "\\udc00",
                                                     "\\ud800\\udc00",
                                                     "\\u00e9",
                                                     "\xed\xa0\x80",
                                                     "\xc3\xa9",
                                                     "\xe0\x80\x80",
                                                     "\xf4\x90\x80\x80",
                                                     "\xc0\xaf",
                                                     "\xf0\x9f\x98\x80",
                                                     "1e999",
                                                     "-0",
                                                     "01",
                                                     "1.",
                                                     ".5",
                                                     "1e",
                                                     "[",
                                                     "]",
                                                     "{",
                                                     "}",
                                                     ",",
                                                     ":",
                                                     "null",
                                                     "\"\"",
                                                     "1.5e+3",
                                                     "NaN",
                                                     "-",
                                                     "\x01",
                                                     "\n  - ",
                                                     "\n- [a, b]\n",
                                                     ": [",
                                                     " &a ",
                                                     " *a",
                                                     " !!str ",
                                                     "99999999999999999999",
                                                     "\t"};
    const size_t at = Below(s.size() + 1);
    switch (Below(6)) {
      case 0:
        if (!s.empty()) s[Below(s.size())] = kBytes[Below(kBytes.size())];
        break;
      case 1:
        if (!s.empty()) s[Below(s.size())] = static_cast<char>(Below(256));
        break;
      case 2:
        s.insert(at, kTokens[Below(kTokens.size())]);
        break;
      case 3:
        s.erase(at, 1 + Below(16));
        break;
      case 4: {
        const size_t from = Below(s.size() + 1);
        s.insert(at, s.substr(from, 1 + Below(32)));
        break;
      }
      default:
        s.resize(at);
        break;
    }
  }

  std::mt19937_64 rng_;
};

}  // namespace tells::testing
