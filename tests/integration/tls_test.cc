// TLS between the real binaries: a server certificate, then client certificates too.
#include <gtest/gtest.h>

#include <cstdlib>
#include <string>
#include <vector>

#include "tests/integration/harness.h"

namespace tells::testing {
namespace {

TEST(Service, TlsWithAServerCertificate) {
  Stack s("tls");
  const std::string cert = s.dir() + "/cert.pem", key = s.dir() + "/key.pem";
  const std::string gen =
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost -addext "
      "subjectAltName=IP:127.0.0.1,DNS:localhost -keyout " +
      key + " -out " + cert + " >/dev/null 2>&1";
  if (std::system(gen.c_str()) != 0) GTEST_SKIP() << "openssl cannot make a test certificate";
  s.StartCoordinator({"--tls-cert", cert, "--tls-key", key});
  // A plaintext client cannot talk to it; one that trusts the certificate can.
  const auto plain = s.Tells({"--timeout", "3", "list"});
  EXPECT_EQ(plain.code, 1) << plain.out;
  EXPECT_NE(plain.err.find("a coordinator serving TLS closes plaintext connections: pass --tls-ca"),
            std::string::npos)
      << plain.err;
  s.StartWorker("tls", 1, {"--tls-ca", cert});
  const auto r = s.Tells({"--tls-ca", cert, "submit", "--wait",
                          s.Write("t.yaml", "name: t\ngame: nav5x5\nalice:\n  steps: 2000\n")});
  EXPECT_EQ(r.code, 0) << r.out << r.err;
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM results"), std::vector<std::string>{"1"});
}

TEST(Service, TlsWithClientCertificates) {
  Stack s("mtls");
  const std::string d = s.dir() + "/";
  const std::string ext = s.Write("san.ext", "subjectAltName=IP:127.0.0.1,DNS:localhost\n");
  auto signed_by_ca = [&](const std::string& name, const std::string& cn, const std::string& extra) {
    return "openssl req -newkey rsa:2048 -nodes -subj /CN=" + cn + " -keyout " + d + name + ".key -out " + d +
           name + ".csr && openssl x509 -req -in " + d + name + ".csr -CA " + d + "ca.pem -CAkey " + d +
           "ca.key -CAcreateserial -days 1 " + extra + " -out " + d + name + ".pem";
  };
  const std::string gen =
      "(openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=tells-test-ca -keyout " + d +
      "ca.key -out " + d + "ca.pem && " + signed_by_ca("server", "localhost", "-extfile " + ext) + " && " +
      signed_by_ca("client", "tells-client", "") +
      " && openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=rogue -keyout " + d +
      "rogue.key -out " + d + "rogue.pem) >/dev/null 2>&1";
  if (std::system(gen.c_str()) != 0) GTEST_SKIP() << "openssl cannot make test certificates";
  s.StartCoordinator(
      {"--tls-cert", d + "server.pem", "--tls-key", d + "server.key", "--tls-client-ca", d + "ca.pem"});
  const std::vector<std::string> trust = {"--timeout", "5", "--tls-ca", d + "ca.pem"};
  auto with = [&](std::vector<std::string> a, const std::vector<std::string>& rest) {
    a.insert(a.end(), rest.begin(), rest.end());
    return a;
  };
  // Without a client certificate, or with one the CA did not sign, the handshake fails.
  EXPECT_EQ(s.Tells(with(trust, {"list"})).code, 1);
  EXPECT_EQ(s.Tells(with(trust, {"--tls-cert", d + "rogue.pem", "--tls-key", d + "rogue.key", "list"})).code,
            1);
  // Half a client identity is bad input, refused before any call.
  const auto half = s.Tells(with(trust, {"--tls-cert", d + "client.pem", "list"}));
  EXPECT_EQ(half.code, 2);
  EXPECT_NE(half.err.find("--tls-cert and --tls-key go together"), std::string::npos) << half.err;
  const auto missing =
      s.Tells(with(trust, {"--tls-cert", d + "nope.pem", "--tls-key", d + "client.key", "list"}));
  EXPECT_EQ(missing.code, 2);
  EXPECT_NE(missing.err.find("nope.pem: cannot open file"), std::string::npos) << missing.err;
  // A key that is not the certificate's is bad usage too, said as such.
  const auto mismatched =
      s.Tells(with(trust, {"--tls-cert", d + "client.pem", "--tls-key", d + "rogue.key", "list"}));
  EXPECT_EQ(mismatched.code, 2);
  EXPECT_NE(mismatched.err.find("rogue.key is not the private key of the certificate"), std::string::npos)
      << mismatched.err;
  // With the CA's client certificate, the worker and the CLI get through.
  const std::vector<std::string> client = {"--tls-ca",       d + "ca.pem", "--tls-cert",
                                           d + "client.pem", "--tls-key",  d + "client.key"};
  s.StartWorker("mtls", 1, client);
  const auto r = s.Tells(with(
      client, {"submit", "--wait", s.Write("t.yaml", "name: t\ngame: nav5x5\nalice:\n  steps: 2000\n")}));
  EXPECT_EQ(r.code, 0) << r.out << r.err;
  EXPECT_EQ(Query(s.db(), "SELECT COUNT(*) FROM results"), std::vector<std::string>{"1"});
}

}  // namespace
}  // namespace tells::testing
