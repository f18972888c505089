// Reading result documents on the coordinator: the canonical fast path gives exactly the
// parts the DOM path gives, any other form still works, and damage is refused.
#include "server/result_doc.h"

#include <gtest/gtest.h>

#include <functional>
#include <string>
#include <vector>

#include "common/base/sha256.h"
#include "common/job/result.h"
#include "nlohmann/json.hpp"
#include "worker/job/run.h"

namespace tells {
namespace {

using ojson = nlohmann::ordered_json;

// A real result from the training library: an Alice (with a policy) on nav5x5.
const std::string& AliceResult() {
  static const std::string doc = [] {
    const nlohmann::json j = {{"role", "alice"}, {"game", "nav5x5"}, {"regularizer", "action"},
                              {"beta", 0.025},   {"seed", 3},        {"steps", 2000}};
    auto spec = ParseJob(j, "test", ".");
    EXPECT_TRUE(spec.ok());
    auto r = RunJob(*spec);
    EXPECT_TRUE(r.ok());
    return r.ok() ? *r : std::string();
  }();
  return doc;
}

// The same document re-signed after `edit` (a valid, non-canonical or changed result).
std::string Resign(const std::string& doc, const std::function<void(ojson&)>& edit) {
  ojson j = ojson::parse(doc);
  j.erase("digest");
  edit(j);
  j["digest"] = Sha256Hex(j.dump());
  return j.dump();
}

void ExpectSameParts(const ResultParts& a, const ResultParts& b) {
  EXPECT_EQ(a.key, b.key);
  EXPECT_EQ(a.digest, b.digest);
  EXPECT_EQ(a.metrics, b.metrics);
  EXPECT_EQ(a.curves_json, b.curves_json);
  EXPECT_EQ(a.policy_json, b.policy_json);
  EXPECT_EQ(a.policy_digest, b.policy_digest);
}

TEST(Sha256, MatchesTheFipsExamples) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(Sha256Hex(std::string(1000000, 'a')),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256, TwoPiecesHashAsTheirConcatenation) {
  EXPECT_EQ(Sha256Hex("a", "bc"), Sha256Hex("abc"));
  EXPECT_EQ(Sha256Hex("", "abc"), Sha256Hex("abc"));
  EXPECT_EQ(Sha256Hex("abc", ""), Sha256Hex("abc"));
  const std::string big(100000, 'x');
  EXPECT_EQ(Sha256Hex(big, "}"), Sha256Hex(big + "}"));
  EXPECT_NE(Sha256Hex("ab", "c"), Sha256Hex("abc", "c"));
}

TEST(ResultDocument, CanonicalAndDomPathsGiveTheSameParts) {
  const std::string& doc = AliceResult();
  auto fast = ReadResultDocument(doc);
  ASSERT_TRUE(fast.ok()) << fast.status();
  // Pretty-printed, the document is valid but not canonical: the DOM path reads it.
  ojson j = ojson::parse(doc);
  const std::string pretty = j.dump(2);
  auto slow = ReadResultDocument(pretty);
  ASSERT_TRUE(slow.ok()) << slow.status();
  ExpectSameParts(*fast, *slow);
  EXPECT_TRUE(fast->canonical);
  EXPECT_FALSE(slow->canonical);

  EXPECT_EQ(fast->key, j["key"].get<std::string>());
  EXPECT_EQ(fast->digest, j["digest"].get<std::string>());
  EXPECT_EQ(fast->curves_json, j["curves"].dump());
  EXPECT_EQ(fast->policy_json, j["policy"].dump());
  EXPECT_EQ(fast->policy_digest, j["policy"]["digest"].get<std::string>());
  ASSERT_FALSE(fast->metrics.empty());
  for (const auto& [name, v] : j["metrics"].items()) {
    if (v.is_number()) {
      EXPECT_EQ(fast->metrics.at(name), v.get<double>()) << name;
    }
  }
}

TEST(ResultDocument, ABobResultHasNoPolicyAndAnEmptyCurvesObjectIsKept) {
  const std::string doc = Resign(AliceResult(), [](ojson& j) {
    j.erase("policy");
    j["curves"] = ojson::object();
  });
  auto r = ReadResultDocument(doc);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->canonical);
  EXPECT_TRUE(r->policy_json.empty());
  EXPECT_EQ(r->curves_json, "{}");
}

TEST(ResultDocument, ChangedContentIsDataLoss) {
  std::string doc = AliceResult();
  const size_t at = doc.find("\"metrics\":{") + 20;
  doc[at] = doc[at] == '1' ? '2' : '1';
  auto r = ReadResultDocument(doc);
  ASSERT_FALSE(r.ok());
  // A changed digit is either still JSON (then the digest says so) or not JSON at all.
  EXPECT_TRUE(r.status().code() == absl::StatusCode::kDataLoss ||
              r.status().code() == absl::StatusCode::kInvalidArgument)
      << r.status();
}

TEST(ResultDocument, NotAResultIsInvalid) {
  for (const std::string doc : {"", "[]", "{", "{\"key\":\"k\"}", "not json", "{\"metrics\":5}"}) {
    auto r = ReadResultDocument(doc);
    ASSERT_FALSE(r.ok()) << doc;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << doc << ": " << r.status();
  }
}

TEST(ResultDocument, BrokenJsonWithAMatchingDigestIsRefused) {
  // A digest computed over bytes that are not JSON: the hash matches, the grammar does not.
  for (const std::string body : {"{\"key\":\"k\",\"metrics\":{},\"curves\":{\"a\":[1,2,]}",
                                 "{\"key\":\"k\",\"metrics\":{},\"curves\":{\"a\":[01]}",
                                 "{\"key\":\"k\",\"metrics\":{},\"policy\":{\"digest\":5}"}) {
    const std::string doc = SignedResult(body);
    auto r = ReadResultDocument(doc);
    EXPECT_FALSE(r.ok()) << doc;
  }
}

TEST(ResultDocument, DuplicateMembersAreRefused) {
  const std::string body = "{\"key\":\"k\",\"metrics\":{\"a\":1},\"metrics\":{\"a\":2}";
  const std::string doc = SignedResult(body);
  auto r = ReadResultDocument(doc);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(std::string(r.status().message()).find("duplicate member metrics"), std::string::npos)
      << r.status();
}

TEST(IsJson, AcceptsValuesAndRefusesTheRest) {
  for (const char* ok :
       {"0", "-0.5e+3", "\"a\\u00e9\\n\"", "[]", "{}", " {\"a\": [true, false, null]} ", "\"\xc3\xa9\"",
        "1E5", "[1,-2.5,3e-2,0]", "[ 1 , 2 ]", "[1,[2,-3],{\"a\":4},\"b\"]"}) {
    EXPECT_TRUE(IsJson(ok)) << ok;
  }
  for (const char* bad :
       {"",       "01",      "1.",       ".5",       "-",        "[1,]",  "{\"a\"}", "{\"a\":1,}",
        "tru",    "\"\\x\"", "\"\x01\"", "\"\xc3\"", "\"\xff\"", "[1] 2", "{'a':1}", "[1,-]",
        "[1,01]", "[1.,2]",  "[1e,2]",   "[1,2,]",   "[-1,",     "[1,2",  "[1,,2]",  "[1,x]"}) {
    EXPECT_FALSE(IsJson(bad)) << bad;
  }
  EXPECT_TRUE(IsJson(std::string(64, '[') + std::string(64, ']')));
  // What the JSON parser that reads the stored text refuses, the grammar refuses too
  // (tests/unit/mutation_test.cc searches for more): halves of UTF-16 surrogate pairs,
  // UTF-8 that is overlong, encodes a surrogate or goes past U+10FFFF, numbers past the
  // largest double.
  for (const std::string& ok : std::vector<std::string>{
           "\"\\ud83d\\ude00\"", "\"\xf0\x9f\x98\x80\"", "\"\xed\x9f\xbf\"", "1e-400",
           "1.7976931348623157e308", "-1e308", "0.00001e310", "1e0000000000000000000300",
           std::string(300, '9'), "1" + std::string(400, '0') + "e-300", "1e-99999999999"}) {
    EXPECT_TRUE(IsJson(ok)) << ok;
    EXPECT_TRUE(nlohmann::json::accept(ok)) << ok;
  }
  for (const std::string& bad : std::vector<std::string>{
           "\"\\ud800\"", "\"\\udc00\"", "\"\\ud800\\u0041\"", "\"\\ud800\\n\"", "\"\xe0\x80\x80\"",
           "\"\xed\xa0\x80\"", "\"\xf4\x90\x80\x80\"", "\"\xc0\xaf\"", "1e400", "-1.8e308", "0.1e9992786187",
           "1e00000000000000000000400", "[1," + std::string(400, '9') + "]",
           "1" + std::string(400, '0') + "e-50", "1" + std::string(400, '0') + ".5"}) {
    EXPECT_FALSE(IsJson(bad)) << bad;
    EXPECT_FALSE(nlohmann::json::accept(bad)) << bad;  // the parser agrees
  }
  EXPECT_FALSE(IsJson(std::string(100, '[') + std::string(100, ']')));  // deeper than 64
  // A number counts as a level of its own, in an array as anywhere else.
  EXPECT_TRUE(IsJson(std::string(64, '[') + "1,2" + std::string(64, ']')));
  EXPECT_FALSE(IsJson(std::string(65, '[') + "1,2" + std::string(65, ']')));
}

}  // namespace
}  // namespace tells
