#include "server/core_budget.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

namespace calib::server {
namespace {

namespace fs = std::filesystem;

class CoreBudgetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("core_budget_test_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
             "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_ / "cpu");
  }
  void TearDown() override { fs::remove_all(root_); }
  void Write(const std::string& rel, const std::string& text) {
    std::ofstream(root_ / rel) << text << "\n";
  }
  fs::path root_;
};

TEST_F(CoreBudgetTest, CgroupV2QuotaRoundsUp) {
  Write("cpu.max", "150000 100000");
  EXPECT_EQ(internal::ReadCgroupQuotaCores(root_), 2);
  Write("cpu.max", "max 100000");
  EXPECT_EQ(internal::ReadCgroupQuotaCores(root_), std::nullopt);
}

TEST_F(CoreBudgetTest, CgroupV1Quota) {
  Write("cpu/cpu.cfs_quota_us", "200000");
  Write("cpu/cpu.cfs_period_us", "100000");
  EXPECT_EQ(internal::ReadCgroupQuotaCores(root_), 2);
  Write("cpu/cpu.cfs_quota_us", "-1");
  EXPECT_EQ(internal::ReadCgroupQuotaCores(root_), std::nullopt);
}

TEST_F(CoreBudgetTest, QuotaCapsTheRequest) {
  Write("cpu.max", "100000 100000");
  absl::StatusOr<CoreBudget> budget = CoreBudget::Detect(8, root_);
  ASSERT_TRUE(budget.ok());
  EXPECT_EQ(budget->cores(), 1);
  EXPECT_NE(budget->explanation().find("cgroup quota 1"), std::string::npos)
      << budget->explanation();
}

TEST_F(CoreBudgetTest, NoQuotaKeepsASmallRequest) {
  absl::StatusOr<CoreBudget> budget = CoreBudget::Detect(1, root_);
  ASSERT_TRUE(budget.ok());
  EXPECT_EQ(budget->cores(), 1);
}

TEST_F(CoreBudgetTest, RejectsZeroCores) {
  absl::StatusOr<CoreBudget> budget = CoreBudget::Detect(0, root_);
  EXPECT_EQ(budget.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(budget.status().message().find("cores is 0"), std::string::npos);
}

}  // namespace
}  // namespace calib::server
