// Auth files: roles, names, duplicates; what each role may call.
#include "server/auth.h"

#include <gtest/gtest.h>

namespace tells {
namespace {

TEST(Auth, EachRoleMayWhatItSaysAndNamesItsHolder) {
  const Auth auth = *Auth::FromText(
      "# tokens\nworker-token-1 worker\nclient-token-1 client alice\nadmin-token-1 admin root\n", "auth.txt");
  EXPECT_EQ(auth.Check("client-token-1", AuthRole::kClient)->name, "alice");
  EXPECT_FALSE(auth.Check("client-token-1", AuthRole::kClient)->admin());
  EXPECT_EQ(auth.Check("client-token-1", AuthRole::kAdmin).status().code(),
            absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(auth.Check("client-token-1", AuthRole::kWorker).status().code(),
            absl::StatusCode::kPermissionDenied);
  EXPECT_TRUE(auth.Check("admin-token-1", AuthRole::kClient)->admin());
  EXPECT_TRUE(auth.Check("admin-token-1", AuthRole::kAdmin).ok());
  // admin is not a worker: a token that speaks for people does not also train.
  EXPECT_EQ(auth.Check("admin-token-1", AuthRole::kWorker).status().code(),
            absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(auth.Check("worker-token-1", AuthRole::kClient).status().code(),
            absl::StatusCode::kPermissionDenied);
  // Without a NAME, a name from the token's hash: stable, and not the token.
  const std::string nameless = auth.Check("worker-token-1", AuthRole::kWorker)->name;
  EXPECT_EQ(nameless.rfind("token-", 0), 0u);
  EXPECT_EQ(nameless.find("worker-token"), std::string::npos);
  EXPECT_EQ(auth.Check("client-token-2", AuthRole::kClient).status().code(),
            absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(auth.Check(std::nullopt, AuthRole::kClient).status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_TRUE(Auth().Check(std::nullopt, AuthRole::kAdmin)->admin());  // no auth file: anything goes
}

TEST(Auth, ATokenGivenTwiceIsRefusedWithoutBeingQuoted) {
  const auto dup = Auth::FromText("same-token-1 client alice\nsame-token-1 admin mallory\n", "auth.txt");
  ASSERT_FALSE(dup.ok());
  EXPECT_EQ(dup.status().message(), "auth.txt:2: this token is given on an earlier line too");
  const auto role = Auth::FromText("secret-token-9 superuser\n", "auth.txt");
  ASSERT_FALSE(role.ok());
  EXPECT_EQ(role.status().message().find("secret-token-9"), std::string::npos) << role.status();
}

}  // namespace
}  // namespace tells
