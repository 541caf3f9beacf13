// Batch uploads through the Database API: AppendBatch's checks and totals,
// GetUploadStatus, ReadBatches and BatchSummaries.
#include <cmath>
#include <future>
#include <memory>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/database.h"
#include "storage/test_util.h"

namespace calib::storage {
namespace {

using ::calib::storage::testing::Batch;
using ::calib::storage::testing::DatabaseTestBase;
using ::calib::storage::testing::Session;
using ::calib::storage::testing::TestHash;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

class BatchTest : public DatabaseTestBase {
 protected:
  void SetUp() override {
    DatabaseTestBase::SetUp();
    CreateHandAndSession();
  }

  absl::StatusOr<AppendResult> Append(BatchRow row) {
    return db_->AppendBatch(std::move(row)).get();
  }

  // Seqs and payloads visited by ReadBatches from `start_seq`.
  std::vector<int64_t> Seqs(int64_t start_seq) {
    std::vector<int64_t> seqs;
    absl::Status status = db_->ReadBatches("hand-1", "s1", start_seq, [&](BatchRow& row) {
      seqs.push_back(row.seq);
      return true;
    });
    EXPECT_TRUE(status.ok()) << status;
    return seqs;
  }
};

TEST_F(BatchTest, EmptySessionStatus) {
  absl::StatusOr<UploadStatusRow> status = db_->GetUploadStatus("hand-1", "s1");
  ASSERT_TRUE(status.ok()) << status.status();
  EXPECT_EQ(status->next_seq, 0);
  EXPECT_EQ(status->batches, 0);
  EXPECT_EQ(status->mocap_frames, 0);
  EXPECT_EQ(status->stored_bytes, 0);
  EXPECT_EQ(status->last_mocap_s, 0);
  EXPECT_EQ(status->last_sensor_s, 0);
  EXPECT_EQ(status->state, SessionState::kOpen);
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s9").status(),
            absl::NotFoundError("session \"robots/hand-1/sessions/s9\" not found"));
}

TEST_F(BatchTest, SequentialAppendsAccumulateTotals) {
  int64_t bytes = 0;
  for (int64_t seq = 0; seq < 5; ++seq) {
    BatchRow row = Batch(seq);
    bytes += static_cast<int64_t>(row.payload.size() + row.summary.size());
    absl::StatusOr<AppendResult> result = Append(row);
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_FALSE(result->duplicate);
    EXPECT_EQ(result->seq, seq);
    EXPECT_EQ(result->mocap_frames, 10 * (seq + 1));
    EXPECT_EQ(result->sensor_samples, 20 * (seq + 1));
  }
  absl::StatusOr<UploadStatusRow> status = db_->GetUploadStatus("hand-1", "s1");
  ASSERT_TRUE(status.ok());
  EXPECT_EQ(status->next_seq, 5);
  EXPECT_EQ(status->batches, 5);
  EXPECT_EQ(status->mocap_frames, 50);
  EXPECT_EQ(status->sensor_samples, 100);
  EXPECT_EQ(status->stored_bytes, bytes);
  EXPECT_DOUBLE_EQ(status->last_mocap_s, 4.9);
  EXPECT_DOUBLE_EQ(status->last_sensor_s, 4.95);
}

TEST_F(BatchTest, DuplicateIsANoOp) {
  ASSERT_TRUE(Append(Batch(0)).ok());
  ASSERT_TRUE(Append(Batch(1)).ok());
  for (int64_t seq : {1, 0}) {
    BatchRow retry = Batch(seq);
    retry.payload = "ignored: the hash decides";
    absl::StatusOr<AppendResult> result = Append(retry);
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_TRUE(result->duplicate);
    EXPECT_EQ(result->seq, seq);
    EXPECT_EQ(result->mocap_frames, 20);  // the session's totals, unchanged
    EXPECT_EQ(result->sensor_samples, 40);
  }
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s1")->next_seq, 2);
  std::vector<std::string> payloads;
  ASSERT_TRUE(db_->ReadBatches("hand-1", "s1", 0,
                               [&](BatchRow& row) {
                                 payloads.push_back(row.payload);
                                 return true;
                               })
                  .ok());
  EXPECT_THAT(payloads, ElementsAre(Batch(0).payload, Batch(1).payload));
}

TEST_F(BatchTest, DifferentContentAtStoredSeqIsAlreadyExists) {
  ASSERT_TRUE(Append(Batch(0)).ok());
  ASSERT_TRUE(Append(Batch(1)).ok());
  BatchRow clash = Batch(1);
  clash.content_hash = TestHash(77);
  absl::Status status = Append(clash).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kAlreadyExists);
  EXPECT_THAT(status.message(), HasSubstr("batch 1 of session \"robots/hand-1/sessions/s1\""));
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s1")->mocap_frames, 20);
}

TEST_F(BatchTest, GapIsFailedPreconditionNamingExpectedAndGot) {
  EXPECT_EQ(Append(Batch(1)).status(),
            absl::FailedPreconditionError(
                "session \"robots/hand-1/sessions/s1\" expects batch seq 0 next, got 1"));
  ASSERT_TRUE(Append(Batch(0)).ok());
  absl::Status status = Append(Batch(5)).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(status.message(), HasSubstr("expects batch seq 1 next, got 5"));
}

TEST_F(BatchTest, SealedSessionRefusesBatches) {
  ASSERT_TRUE(Append(Batch(0)).ok());
  ASSERT_TRUE(db_->SealSession("hand-1", "s1").get().ok());
  for (int64_t seq : {0, 1}) {  // neither a retry nor a new batch
    absl::Status status = Append(Batch(seq)).status();
    EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(status.message(), HasSubstr("session \"robots/hand-1/sessions/s1\" is sealed"));
  }
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s1")->state, SessionState::kSealed);
}

TEST_F(BatchTest, UnknownSessionIsNotFound) {
  EXPECT_EQ(Append(Batch(0, "hand-1", "s9")).status(),
            absl::NotFoundError("session \"robots/hand-1/sessions/s9\" not found"));
  EXPECT_EQ(Append(Batch(0, "hand-9", "s1")).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(BatchTest, BackwardsTimestampAcrossBatchesIsInvalid) {
  ASSERT_TRUE(Append(Batch(0)).ok());  // mocap ends 0.9, sensors 0.95
  BatchRow mocap = Batch(1);
  mocap.mocap_first_s = 0.5;
  EXPECT_EQ(Append(mocap).status(),
            absl::InvalidArgumentError(
                "batch 1 of session \"robots/hand-1/sessions/s1\": mocap stream starts at "
                "0.500000 s, earlier than its last stored timestamp 0.900000 s"));
  BatchRow sensors = Batch(1);
  sensors.sensor_first_s = 0.925;
  absl::Status status = Append(sensors).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("sensors stream starts at 0.925000 s"));
  EXPECT_THAT(status.message(), HasSubstr("0.950000 s"));
  // Starting exactly at the last stored timestamp is fine.
  BatchRow touching = Batch(1);
  touching.mocap_first_s = 0.9;
  touching.sensor_first_s = 0.95;
  EXPECT_TRUE(Append(touching).ok());
}

TEST_F(BatchTest, EmptyStreamIgnoresTimestamps) {
  ASSERT_TRUE(Append(Batch(0)).ok());
  BatchRow no_mocap = Batch(1);
  no_mocap.mocap_frames = 0;
  no_mocap.mocap_first_s = no_mocap.mocap_last_s = std::numeric_limits<double>::quiet_NaN();
  ASSERT_TRUE(Append(no_mocap).ok());
  EXPECT_DOUBLE_EQ(db_->GetUploadStatus("hand-1", "s1")->last_mocap_s, 0.9);
  // The next mocap frames are still checked against batch 0's.
  BatchRow early = Batch(2);
  early.mocap_first_s = 0.1;
  EXPECT_EQ(Append(early).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(Append(Batch(2)).ok());
}

TEST_F(BatchTest, MalformedBatchIsInvalidBeforeQueuing) {
  BatchRow negative_seq = Batch(-1);
  BatchRow negative_count = Batch(0);
  negative_count.sensor_samples = -3;
  BatchRow reversed = Batch(0);
  reversed.mocap_first_s = 2;
  reversed.mocap_last_s = 1;
  BatchRow infinite = Batch(0);
  infinite.sensor_last_s = std::numeric_limits<double>::infinity();
  for (const BatchRow& row : {negative_seq, negative_count, reversed, infinite}) {
    EXPECT_EQ(Append(row).status().code(), absl::StatusCode::kInvalidArgument) << row.seq;
  }
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s1")->next_seq, 0);
}

// Appends queued back to back (and so mostly coalesced into shared
// transactions): the rejected ones store nothing and do not disturb the rest.
// writer_test.cc forces the coalescing; here the outcome is the same either way.
TEST_F(BatchTest, RejectedBatchesAmongQueuedOnesAffectNothing) {
  BatchRow clash = Batch(1);
  clash.content_hash = TestHash(5);
  BatchRow backwards = Batch(3);
  backwards.mocap_first_s = 1.0;
  std::vector<BatchRow> rows = {Batch(0),  Batch(1), clash,    Batch(2), Batch(4),
                                backwards, Batch(3), Batch(4), Batch(2)};
  std::vector<std::future<absl::StatusOr<AppendResult>>> results;
  for (BatchRow& row : rows) results.push_back(db_->AppendBatch(row));
  std::vector<absl::StatusCode> codes;
  std::vector<bool> duplicates;
  for (auto& result : results) {
    absl::StatusOr<AppendResult> r = result.get();
    codes.push_back(r.status().code());
    duplicates.push_back(r.ok() && r->duplicate);
  }
  using enum absl::StatusCode;
  EXPECT_THAT(codes, ElementsAre(kOk, kOk, kAlreadyExists, kOk, kFailedPrecondition,
                                 kInvalidArgument, kOk, kOk, kOk));
  EXPECT_THAT(duplicates,
              ElementsAre(false, false, false, false, false, false, false, false, true));
  absl::StatusOr<UploadStatusRow> status = db_->GetUploadStatus("hand-1", "s1");
  EXPECT_EQ(status->next_seq, 5);
  EXPECT_EQ(status->mocap_frames, 50);
  EXPECT_THAT(Seqs(0), ElementsAre(0, 1, 2, 3, 4));
  std::vector<std::string> hashes;
  ASSERT_TRUE(db_->ReadBatches("hand-1", "s1", 0,
                               [&](BatchRow& row) {
                                 hashes.push_back(row.content_hash);
                                 return true;
                               })
                  .ok());
  EXPECT_THAT(hashes, ElementsAre(TestHash(1000), TestHash(1001), TestHash(1002), TestHash(1003),
                                  TestHash(1004)));
}

// The same queue as one upload stream's chain: after the first refusal
// nothing more is stored, whether the later batches share its transaction or
// not, so a stream never has a batch stored behind a refused one.
TEST_F(BatchTest, AChainStoresNothingAfterItsFirstRefusal) {
  BatchRow clash = Batch(1);
  clash.content_hash = TestHash(5);
  std::vector<BatchRow> rows = {Batch(0), Batch(1), clash, Batch(2), Batch(3)};
  auto chain = std::make_shared<AppendChain>();
  std::vector<std::promise<absl::StatusOr<AppendResult>>> promises(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    db_->AppendBatch(rows[i], chain, [&promises, i](absl::StatusOr<AppendResult> r) {
      promises[i].set_value(std::move(r));
    });
  }
  std::vector<absl::StatusCode> codes;
  std::vector<std::string> messages;
  for (auto& promise : promises) {
    absl::StatusOr<AppendResult> r = promise.get_future().get();
    codes.push_back(r.status().code());
    messages.emplace_back(r.status().message());
  }
  using enum absl::StatusCode;
  EXPECT_THAT(codes, ElementsAre(kOk, kOk, kAlreadyExists, kFailedPrecondition,
                                 kFailedPrecondition));
  EXPECT_THAT(messages[3], HasSubstr("batch seq=2 not stored: batch seq=1 of the same stream"));
  EXPECT_EQ(chain->refused_seq(), 1);
  EXPECT_THAT(Seqs(0), ElementsAre(0, 1));

  // A malformed row refuses at once, and its chain stays refused.
  auto chain2 = std::make_shared<AppendChain>();
  BatchRow malformed = Batch(2);
  malformed.mocap_frames = -1;
  absl::Status inline_result;
  db_->AppendBatch(malformed, chain2, [&](absl::StatusOr<AppendResult> r) {
    inline_result = r.status();
  });
  EXPECT_EQ(inline_result.code(), kInvalidArgument);
  std::promise<absl::StatusOr<AppendResult>> after;
  db_->AppendBatch(Batch(2), chain2,
                   [&](absl::StatusOr<AppendResult> r) { after.set_value(std::move(r)); });
  EXPECT_EQ(after.get_future().get().status().code(), kFailedPrecondition);
  EXPECT_THAT(Seqs(0), ElementsAre(0, 1));

  // A refusal reached before earlier batches were written (a malformed row
  // is refused at once) refuses only the batches queued after it.
  auto chain3 = std::make_shared<AppendChain>();
  std::promise<absl::StatusOr<AppendResult>> first;
  db_->AppendBatch(Batch(2), chain3,
                   [&](absl::StatusOr<AppendResult> r) { first.set_value(std::move(r)); });
  db_->AppendBatch(malformed, chain3, [](absl::StatusOr<AppendResult>) {});
  EXPECT_TRUE(first.get_future().get().ok()) << "queued before the refusal: stored";
  EXPECT_THAT(Seqs(0), ElementsAre(0, 1, 2));
}

TEST_F(BatchTest, ReadBatchesInOrderFromStartSeq) {
  for (int64_t seq = 0; seq < 6; ++seq) ASSERT_TRUE(Append(Batch(seq)).ok());
  EXPECT_THAT(Seqs(0), ElementsAre(0, 1, 2, 3, 4, 5));
  EXPECT_THAT(Seqs(3), ElementsAre(3, 4, 5));
  EXPECT_THAT(Seqs(6), ElementsAre());

  // Every field comes back as stored.
  ASSERT_TRUE(db_->ReadBatches("hand-1", "s1", 4,
                               [&](BatchRow& row) {
                                 BatchRow want = Batch(4);
                                 EXPECT_EQ(row.robot_id, "hand-1");
                                 EXPECT_EQ(row.session_id, "s1");
                                 EXPECT_EQ(row.seq, 4);
                                 EXPECT_EQ(row.payload, want.payload);
                                 EXPECT_EQ(row.summary, want.summary);
                                 EXPECT_EQ(row.content_hash, want.content_hash);
                                 EXPECT_EQ(row.mocap_frames, want.mocap_frames);
                                 EXPECT_EQ(row.sensor_samples, want.sensor_samples);
                                 EXPECT_EQ(row.mocap_first_s, want.mocap_first_s);
                                 EXPECT_EQ(row.mocap_last_s, want.mocap_last_s);
                                 EXPECT_EQ(row.sensor_first_s, want.sensor_first_s);
                                 EXPECT_EQ(row.sensor_last_s, want.sensor_last_s);
                                 return false;
                               })
                  .ok());

  // Returning false stops the visit.
  int visited = 0;
  ASSERT_TRUE(db_->ReadBatches("hand-1", "s1", 0, [&](BatchRow&) { return ++visited < 2; }).ok());
  EXPECT_EQ(visited, 2);
  EXPECT_EQ(db_->ReadBatches("hand-1", "s9", 0, [](BatchRow&) { return true; }).code(),
            absl::StatusCode::kNotFound);
}

TEST_F(BatchTest, ReadBatchesIsOneSnapshot) {
  for (int64_t seq = 0; seq < 3; ++seq) ASSERT_TRUE(Append(Batch(seq)).ok());
  std::vector<int64_t> seen;
  ASSERT_TRUE(db_->ReadBatches("hand-1", "s1", 0,
                               [&](BatchRow& row) {
                                 // Commits made mid-read are not visible to this read.
                                 if (row.seq == 0) {
                                   EXPECT_TRUE(Append(Batch(3)).ok());
                                 }
                                 seen.push_back(row.seq);
                                 return true;
                               })
                  .ok());
  EXPECT_THAT(seen, ElementsAre(0, 1, 2));
  EXPECT_THAT(Seqs(0), ElementsAre(0, 1, 2, 3));
}

TEST_F(BatchTest, SummariesInSeqOrder) {
  for (int64_t seq = 0; seq < 3; ++seq) ASSERT_TRUE(Append(Batch(seq)).ok());
  absl::StatusOr<std::vector<std::string>> summaries = db_->BatchSummaries("hand-1", "s1");
  ASSERT_TRUE(summaries.ok());
  EXPECT_THAT(*summaries, ElementsAre("summary-0", "summary-1", "summary-2"));
  EXPECT_EQ(db_->BatchSummaries("hand-1", "s9").status().code(), absl::StatusCode::kNotFound);
}

TEST_F(BatchTest, SessionsAreIndependent) {
  ASSERT_TRUE(db_->CreateSession(Session("hand-1", "s2")).get().ok());
  ASSERT_TRUE(Append(Batch(0)).ok());
  ASSERT_TRUE(Append(Batch(0, "hand-1", "s2")).ok());
  ASSERT_TRUE(Append(Batch(1, "hand-1", "s2")).ok());
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s1")->next_seq, 1);
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s2")->next_seq, 2);
}

// Realistically sized payloads (~400 KB, deterministic bytes) survive a
// reopen byte for byte.
TEST_F(BatchTest, LargePayloadsRoundTripAcrossReopen) {
  std::mt19937_64 bytes(42);
  std::vector<std::string> payloads;
  for (int64_t seq = 0; seq < 4; ++seq) {
    std::string payload(400 * 1024 + seq, '\0');
    for (char& c : payload) c = static_cast<char>(bytes());
    BatchRow row = Batch(seq);
    row.payload = payload;
    payloads.push_back(payload);
    ASSERT_TRUE(Append(row).ok());
  }
  Reopen();
  std::vector<std::string> read;
  ASSERT_TRUE(db_->ReadBatches("hand-1", "s1", 0,
                               [&](BatchRow& row) {
                                 read.push_back(std::move(row.payload));
                                 return true;
                               })
                  .ok());
  EXPECT_EQ(read, payloads);
}

// Optional smoke run at production scale (about 100 MB: 300 batches of
// 350 KB, queued 16 at a time). It asserts correctness only, never timing;
// bench/ measures speed. Run with --gtest_also_run_disabled_tests.
TEST_F(BatchTest, DISABLED_ProductionSizedUpload) {
  const std::string payload(350 * 1000, 'x');
  for (int64_t seq = 0; seq < 300; seq += 16) {
    std::vector<std::future<absl::StatusOr<AppendResult>>> burst;
    for (int64_t k = seq; k < std::min<int64_t>(seq + 16, 300); ++k) {
      BatchRow row = Batch(k);
      row.payload = payload;
      burst.push_back(db_->AppendBatch(std::move(row)));
    }
    for (auto& result : burst) ASSERT_TRUE(result.get().ok());
  }
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s1")->next_seq, 300);
  EXPECT_EQ(db_->BatchSummaries("hand-1", "s1")->size(), 300u);
}

}  // namespace
}  // namespace calib::storage
