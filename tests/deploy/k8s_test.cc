// The Kubernetes manifests, rendered by `kubectl kustomize deploy/k8s` without a cluster:
// kinds, selectors matching labels, probes, volumes, the token Secret wired into both.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cstdio>
#include <map>
#include <string>

namespace {

std::string Shell(const std::string& cmd, int* rc) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  if (p == nullptr) {
    *rc = -1;
    return out;
  }
  char buf[4096];
  size_t n = 0;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  *rc = pclose(p);
  return out;
}

class Manifests : public ::testing::Test {
 protected:
  void SetUp() override {
    int rc = 0;
    Shell("command -v kubectl >/dev/null 2>&1", &rc);
    if (rc != 0) GTEST_SKIP() << "kubectl not installed (deploy/install-deps.sh installs kubernetes-client)";
    const std::string yaml = Shell("kubectl kustomize " TELLS_SOURCE_DIR "/deploy/k8s 2>&1", &rc);
    ASSERT_EQ(rc, 0) << yaml;
    for (const auto& doc : YAML::LoadAll(yaml)) {
      objects_[doc["kind"].as<std::string>() + "/" + doc["metadata"]["name"].as<std::string>()] = doc;
    }
  }
  YAML::Node Get(const std::string& kind, const std::string& prefix) {
    for (const auto& [k, v] : objects_) {
      if (k.rfind(kind + "/" + prefix, 0) == 0) return v;
    }
    ADD_FAILURE() << "no " << kind << " " << prefix;
    return YAML::Node();
  }
  std::map<std::string, YAML::Node> objects_;
};

TEST_F(Manifests, KindsAndSelectors) {
  const YAML::Node sts = Get("StatefulSet", "tells-coordinator");
  const YAML::Node dep = Get("Deployment", "tells-worker");
  const YAML::Node svc = Get("Service", "tells-coordinator");
  Get("Secret", "tells-tokens");
  EXPECT_EQ(objects_.size(), 6u);  // and the dashboard's Deployment and Service
  for (const YAML::Node& w : {sts, dep}) {
    const auto match = w["spec"]["selector"]["matchLabels"];
    const auto labels = w["spec"]["template"]["metadata"]["labels"];
    for (auto it = match.begin(); it != match.end(); ++it) {
      EXPECT_EQ(labels[it->first.as<std::string>()].as<std::string>(), it->second.as<std::string>());
    }
  }
  const auto sel = svc["spec"]["selector"];
  for (auto it = sel.begin(); it != sel.end(); ++it) {
    EXPECT_EQ(sts["spec"]["template"]["metadata"]["labels"][it->first.as<std::string>()].as<std::string>(),
              it->second.as<std::string>());
  }
  EXPECT_EQ(sts["spec"]["serviceName"].as<std::string>(), svc["metadata"]["name"].as<std::string>());
  EXPECT_EQ(sts["spec"]["replicas"].as<int>(), 1);  // one writer of the SQLite file
  EXPECT_GE(dep["spec"]["replicas"].as<int>(), 1);
}

TEST_F(Manifests, ProbesVolumesResourcesAndGracePeriod) {
  const YAML::Node sts = Get("StatefulSet", "tells-coordinator");
  const YAML::Node dep = Get("Deployment", "tells-worker");
  const auto c = sts["spec"]["template"]["spec"]["containers"][0];
  EXPECT_EQ(c["readinessProbe"]["grpc"]["port"].as<int>(), 7070);
  EXPECT_EQ(c["livenessProbe"]["grpc"]["port"].as<int>(), 7070);
  EXPECT_TRUE(c["resources"]["requests"]["cpu"]);
  bool data_mounted = false;
  for (const auto& m : c["volumeMounts"]) data_mounted |= m["name"].as<std::string>() == "data";
  EXPECT_TRUE(data_mounted);
  EXPECT_EQ(sts["spec"]["volumeClaimTemplates"][0]["metadata"]["name"].as<std::string>(), "data");
  const auto w = dep["spec"]["template"]["spec"]["containers"][0];
  EXPECT_TRUE(w["readinessProbe"]["exec"]);
  EXPECT_TRUE(w["livenessProbe"]["exec"]);
  EXPECT_TRUE(w["resources"]["requests"]["cpu"]);
  EXPECT_GE(dep["spec"]["template"]["spec"]["terminationGracePeriodSeconds"].as<int>(), 30);
}

TEST_F(Manifests, TheTokenSecretIsWiredIntoBoth) {
  const std::string secret = Get("Secret", "tells-tokens")["metadata"]["name"].as<std::string>();
  EXPECT_TRUE(Get("Secret", "tells-tokens")["data"]["auth.txt"]);
  EXPECT_TRUE(Get("Secret", "tells-tokens")["data"]["worker-token"]);
  for (const char* kind : {"StatefulSet", "Deployment"}) {
    const YAML::Node w = Get(kind, kind == std::string("Deployment") ? "tells-worker" : "tells-");
    bool found = false;
    for (const auto& v : w["spec"]["template"]["spec"]["volumes"]) {
      if (v["secret"])
        found |= v["secret"]["secretName"].as<std::string>() == secret;  // hashed name, rewritten
    }
    EXPECT_TRUE(found) << kind;
  }
}

TEST_F(Manifests, TheDashboardIsAClusterIpServiceOfTheCoordinatorWithNoTokenOfItsOwn) {
  const YAML::Node dep = Get("Deployment", "tells-dashboard");
  const YAML::Node svc = Get("Service", "tells-dashboard");
  EXPECT_EQ(svc["spec"]["type"].as<std::string>(), "ClusterIP");
  const auto labels = dep["spec"]["template"]["metadata"]["labels"];
  for (auto it = svc["spec"]["selector"].begin(); it != svc["spec"]["selector"].end(); ++it)
    EXPECT_EQ(labels[it->first.as<std::string>()].as<std::string>(), it->second.as<std::string>());
  const auto c = dep["spec"]["template"]["spec"]["containers"][0];
  std::string args;
  for (const auto& a : c["args"]) args += a.as<std::string>() + " ";
  EXPECT_NE(args.find("--coordinator tells-coordinator:7070 dashboard"), std::string::npos) << args;
  EXPECT_EQ(c["readinessProbe"]["httpGet"]["path"].as<std::string>(), "/");
  EXPECT_FALSE(dep["spec"]["template"]["spec"]["volumes"]);  // browsers sign in with their own token
}

}  // namespace
