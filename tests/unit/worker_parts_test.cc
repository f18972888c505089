// The worker's parts alone, with no coordinator: the spool's files, the job queue's hold
// policy, and the delivery of results (gathering, settling by outcome, keeping what the
// coordinator does not record, pausing the spool) with a clock the test sets.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>

#include "common/base/strings.h"
#include "worker/delivery.h"
#include "worker/job_queue.h"
#include "worker/spool.h"

namespace tells {
namespace {

namespace fs = std::filesystem;

std::string FreshDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/worker_parts_" + name;
  fs::remove_all(dir);
  return dir;
}

v1::CompletedJob Result(int64_t job, int64_t lease) {
  v1::CompletedJob c;
  c.set_job_id(job);
  c.set_lease_id(lease);
  c.set_key(Cat("k", job));  // (not "k" + ...: GCC 12 warns falsely, -Wrestrict)
  c.mutable_result()->set_key(c.key());
  return c;
}

TEST(Spool, KeepsReadsListsAndNamesResults) {
  Spool spool(FreshDir("spool"));
  ASSERT_TRUE(spool.Open().ok());
  auto file = spool.Keep(Result(7, 42));
  ASSERT_TRUE(file.ok()) << file.status();
  EXPECT_EQ(file->filename(), "job-7-42.pb");
  EXPECT_EQ(Spool::IdsOf(*file), std::make_pair(int64_t{7}, int64_t{42}));
  EXPECT_EQ(Spool::IdsOf("other.pb"), std::nullopt);
  auto read = spool.Read(*file);
  ASSERT_TRUE(read.ok());
  EXPECT_EQ(read->key(), "k7");
  std::ofstream(spool.dir() / "job-8-1.json") << "{\"an older worker's\": 1}";
  std::ofstream(spool.dir() / "job-9-1.pb") << "not a result";
  std::ofstream(spool.dir() / "notes.txt") << "not the spool's";
  EXPECT_EQ(spool.List().size(), 3u);
  EXPECT_EQ(spool.Read(spool.dir() / "job-8-1.json").status().code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(spool.Read(spool.dir() / "job-9-1.pb").status().code(), absl::StatusCode::kDataLoss);
  spool.Remove(*file);
  EXPECT_EQ(spool.Read(*file).status().code(), absl::StatusCode::kNotFound);
}

google::protobuf::RepeatedPtrField<v1::LeasedJob> Leased(std::initializer_list<int64_t> ids) {
  google::protobuf::RepeatedPtrField<v1::LeasedJob> jobs;
  for (int64_t id : ids) {
    auto* j = jobs.Add();
    j->set_job_id(id);
    j->set_lease_id(100 + id);
  }
  return jobs;
}

TEST(JobQueue, HoldsAbout400MsOfWorkPerSlotBetween2And64) {
  JobQueue q(2);
  EXPECT_EQ(q.Hold(), 4);  // 2 a slot until a job ran
  EXPECT_EQ(q.Ask(), 4);
  EXPECT_EQ(q.Ask(), 0);  // all asked for already
  q.Answered(4);
  auto jobs = Leased({1});
  EXPECT_TRUE(q.Add(&jobs).empty());
  ASSERT_TRUE(q.Take(absl::ZeroDuration()).has_value());
  q.Ran(10.0);  // 10 ms jobs: 40 a slot
  EXPECT_EQ(q.Hold(), 80);
  EXPECT_EQ(q.Ask(), 64);  // at most 64 in one call
  q.Answered(64);
  for (int i = 0; i < 30; ++i) q.Ran(10000.0);  // long jobs: 2 a slot again
  EXPECT_EQ(q.Hold(), 4);
}

TEST(JobQueue, RunsLowAndIdleAndListsWhatItHolds) {
  JobQueue q(2);
  EXPECT_TRUE(q.Low());
  EXPECT_TRUE(q.Idle());
  auto jobs = Leased({1, 2, 3});
  q.Add(&jobs);
  EXPECT_FALSE(q.Low());  // 3 held, more than max(2 slots, hold 4 / 4)
  EXPECT_FALSE(q.Idle());
  auto a = q.Take(absl::ZeroDuration());
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(a->first.job_id(), 1);
  a->second->fraction.store(0.5);
  q.Cancel(1);
  EXPECT_TRUE(a->second->cancel.load());
  const auto held = q.Held();
  ASSERT_EQ(held.size(), 3u);  // running and queued
  EXPECT_EQ(held[0].job_id(), 1);
  EXPECT_EQ(held[0].lease_id(), 101);
  EXPECT_EQ(held[0].fraction(), 0.5);
  q.Release(1);
  EXPECT_FALSE(q.Ran(5.0));  // jobs 2 and 3 are still queued
  EXPECT_EQ(q.Held().size(), 2u);
}

TEST(JobQueue, ClosingGivesTheQueuedJobsBackAndRefusesMore) {
  JobQueue q(1);
  auto jobs = Leased({1, 2});
  q.Add(&jobs);
  ASSERT_TRUE(q.Take(absl::ZeroDuration()).has_value());
  const auto left = q.Close();
  ASSERT_EQ(left.size(), 1u);
  EXPECT_EQ(left[0].job_id(), 2);
  EXPECT_EQ(q.Held().size(), 1u);  // the running one, until its slot releases it
  EXPECT_FALSE(q.Take(absl::ZeroDuration()).has_value());
  auto late = Leased({3});
  EXPECT_EQ(q.Add(&late).size(), 1u);
  EXPECT_EQ(q.Ask(), 0);
  EXPECT_TRUE(q.closed());
}

class FakeClock final : public Clock {
 public:
  SteadyTime Now() const override { return now; }
  SteadyTime now{std::chrono::seconds(1000)};
};

// Answers every call as told; records what was sent.
class FakeSender final : public ResultSender {
 public:
  Reply Send(google::protobuf::RepeatedPtrField<v1::CompletedJob>* results, bool lease) override {
    std::vector<int64_t> ids;
    for (const auto& r : *results) ids.push_back(r.job_id());
    calls.push_back(ids);
    leased.push_back(lease);
    Reply reply;
    reply.status = status;
    if (!status.ok()) return reply;
    for (const auto& r : *results) {
      v1::CompleteOutcome o;
      o.set_job_id(r.job_id());
      const auto code = codes.find(r.job_id());
      if (code != codes.end()) {
        o.set_code(static_cast<int>(code->second));
        o.set_error("told so");
      } else {
        o.set_accepted(true);
      }
      reply.outcomes.push_back(o);
    }
    return reply;
  }
  grpc::Status status = grpc::Status::OK;
  std::map<int64_t, grpc::StatusCode> codes;  // per job; OK if not here
  std::vector<std::vector<int64_t>> calls;
  std::vector<bool> leased;
};

class DeliveryTest : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_TRUE(spool_.Open().ok()); }
  bool idle_ = false;
  FakeClock clock_;
  FakeSender sender_;
  Spool spool_{FreshDir(::testing::UnitTest::GetInstance()->current_test_info()->name())};
  Delivery delivery_{&sender_, &spool_, &clock_, [this] { return idle_; }};
};

TEST_F(DeliveryTest, AResultWaitsForCompanyUntilDueOrFullOrIdle) {
  delivery_.Post(Result(1, 1));
  EXPECT_TRUE(delivery_.TakeDue(clock_.now).empty());
  EXPECT_TRUE(delivery_.TakeDue(clock_.now + kGather - std::chrono::milliseconds(1)).empty());
  EXPECT_EQ(delivery_.TakeDue(clock_.now + kGather).size(), 1u);
  for (int64_t j = 1; j <= static_cast<int64_t>(kBatch) + 3; ++j) delivery_.Post(Result(j, 1));
  EXPECT_EQ(delivery_.TakeDue(clock_.now).size(), kBatch);  // full: at once, and no more than a batch
  EXPECT_TRUE(delivery_.TakeDue(clock_.now).empty());       // the 3 left wait again
  idle_ = true;
  EXPECT_EQ(delivery_.TakeDue(clock_.now).size(), 3u);  // nothing more is coming
}

TEST_F(DeliveryTest, EachResultIsSettledByItsOutcome) {
  for (int64_t j = 1; j <= 4; ++j) delivery_.Post(Result(j, 1));
  EXPECT_EQ(delivery_.Delivering(), (std::vector<int64_t>{1, 2, 3, 4}));
  sender_.codes = {{2, grpc::StatusCode::RESOURCE_EXHAUSTED},  // could not write: kept
                   {3, grpc::StatusCode::INVALID_ARGUMENT}};   // refused for good: dropped
  auto batch = delivery_.TakeDue(clock_.now + kGather);
  ASSERT_EQ(batch.size(), 4u);
  EXPECT_TRUE(delivery_.Send(&batch, /*lease=*/true));
  EXPECT_EQ(sender_.leased, std::vector<bool>{true});
  EXPECT_EQ(delivery_.Delivering(), (std::vector<int64_t>{2}));
  const auto files = spool_.List();
  ASSERT_EQ(files.size(), 1u);
  EXPECT_EQ(files[0].filename(), "job-2-1.pb");
  // The spool goes again, without leasing; once recorded the file is gone.
  sender_.codes.clear();
  EXPECT_TRUE(delivery_.SpoolDue(clock_.now));
  delivery_.DeliverSpool();
  EXPECT_EQ(sender_.calls.back(), std::vector<int64_t>{2});
  EXPECT_EQ(sender_.leased.back(), false);
  EXPECT_TRUE(spool_.List().empty());
  EXPECT_TRUE(delivery_.Delivering().empty());
}

TEST_F(DeliveryTest, ACoordinatorAwayKeepsEverythingAndTheSpoolIsTriedWhenItIsBack) {
  delivery_.Post(Result(1, 1));
  delivery_.Post(Result(2, 1));
  sender_.status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "away");
  auto batch = delivery_.TakeDue(clock_.now + kGather);
  EXPECT_FALSE(delivery_.Send(&batch, true));  // did not reach it
  EXPECT_EQ(spool_.List().size(), 2u);
  EXPECT_EQ(delivery_.Delivering(), (std::vector<int64_t>{1, 2}));
  delivery_.DeliverSpool();  // still away: nothing lost
  EXPECT_EQ(spool_.List().size(), 2u);
  sender_.status = grpc::Status::OK;
  EXPECT_TRUE(delivery_.SpoolDue(clock_.now));
  delivery_.DeliverSpool();
  EXPECT_TRUE(spool_.List().empty());
  EXPECT_TRUE(delivery_.Delivering().empty());
}

TEST_F(DeliveryTest, ARefusingCoordinatorIsSentTheSpoolAfterPausesThatDoubleTo16s) {
  delivery_.Post(Result(1, 1));
  sender_.codes = {{1, grpc::StatusCode::RESOURCE_EXHAUSTED}};  // a full disk, say
  auto batch = delivery_.TakeDue(clock_.now + kGather);
  EXPECT_TRUE(delivery_.Send(&batch, true));
  std::vector<int> pauses;
  for (int round = 0; round < 6; ++round) {
    ASSERT_TRUE(delivery_.SpoolDue(clock_.now));
    delivery_.DeliverSpool();  // refused again: the next pass waits
    int waited = 0;
    while (!delivery_.SpoolDue(clock_.now)) {
      clock_.now += std::chrono::milliseconds(500);
      waited += 500;
    }
    pauses.push_back(waited);
  }
  EXPECT_EQ(pauses, (std::vector<int>{1000, 2000, 4000, 8000, 16000, 16000}));
  sender_.codes.clear();
  delivery_.DeliverSpool();
  EXPECT_TRUE(spool_.List().empty());
}

TEST_F(DeliveryTest, AnUnreadableSpooledResultIsDroppedAndNoLongerListed) {
  delivery_.Post(Result(5, 9));
  sender_.status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "away");
  auto batch = delivery_.TakeDue(clock_.now + kGather);
  delivery_.Send(&batch, true);
  ASSERT_EQ(spool_.List().size(), 1u);
  std::ofstream(spool_.List()[0], std::ios::trunc) << "damaged";
  sender_.status = grpc::Status::OK;
  delivery_.DeliverSpool();
  EXPECT_TRUE(spool_.List().empty());
  EXPECT_TRUE(delivery_.Delivering().empty());  // its job runs again
}

TEST_F(DeliveryTest, AJobRunTwiceIsListedOnceUntilBothResultsAreSettled) {
  delivery_.Post(Result(3, 1));
  delivery_.Post(Result(3, 2));  // its first lease was lost, and it ran again
  EXPECT_EQ(delivery_.Delivering(), std::vector<int64_t>{3});
  auto batch = delivery_.TakeDue(clock_.now + kGather);
  ASSERT_EQ(batch.size(), 2u);
  auto first = std::vector<Outgoing>{};
  first.push_back(std::move(batch[0]));
  EXPECT_TRUE(delivery_.Send(&first, false));
  EXPECT_EQ(delivery_.Delivering(), std::vector<int64_t>{3});
  auto second = std::vector<Outgoing>{};
  second.push_back(std::move(batch[1]));
  EXPECT_TRUE(delivery_.Send(&second, false));
  EXPECT_TRUE(delivery_.Delivering().empty());
}

}  // namespace
}  // namespace tells
