// pipeline/distribution: work packets (round trip; every cut, a garbled or
// foreign buffer refused by name) and the MPI session: two ranks under
// mpirun exchange packets, and a rank that fails ends the job naming itself.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>

#include "core/error.h"
#include "pipeline/distribution/mpi_session.h"
#include "pipeline/distribution/work_packet.h"
#include "tests/support/cli_run.h"
#include "tests/support/errors.h"
#include "tests/support/mpi_run.h"

using namespace r3;

namespace {

WorkPacket sample_packet() {
  WorkPacket p;
  std::vector<float> pts(61 * 3);
  std::mt19937 rng(3);
  for (auto& v : pts) v = std::uniform_real_distribution<float>(-5, 5)(rng);
  p.add_floats("pts3d", 17, pts);
  p.add_floats("conf_in", 17, std::vector<float>(61, 0.25f));
  p.add_ints("nodes", -1, std::vector<int32_t>{4, 9, 17, 127});
  p.add_floats("empty", 3, {});
  return p;
}

// What decoding `bytes` throws ("" when it decodes).
std::string decode_error(std::span<const uint8_t> bytes) {
  return r3::test::error_of([&] { decode_packet(bytes, "rank 1"); });
}

// `mpirun -n 2` on this test binary with `filter`.
r3::test::RunResult run_two_ranks(const std::string& filter) {
  const std::string self = std::filesystem::read_symlink("/proc/self/exe").string();
  return r3::test::run_command(r3::test::mpirun_prefix() + " -n 2 '" + self + "' --gtest_color=no --gtest_filter='" +
                               filter + "'");
}

}  // namespace

TEST(WorkPacket, RoundTripsEveryEntry) {
  const WorkPacket p = sample_packet();
  const auto bytes = encode_packet(p);
  const WorkPacket back = decode_packet(bytes, "rank 1");
  EXPECT_EQ(back.entries, p.entries);
  EXPECT_EQ(back.at("pts3d", 17).floats.size(), 183u);
  EXPECT_EQ(back.at("nodes").ints, (std::vector<int32_t>{4, 9, 17, 127}));
  EXPECT_TRUE(back.contains("empty", 3));
  EXPECT_EQ(p.payload_bytes(), (183u + 61u + 4u) * 4u);
  try {
    back.at("pts3d", 5);
    ADD_FAILURE() << "no error for a missing entry";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "work packet has no pts3d of image 5");
  }
}

TEST(WorkPacket, RefusesCutGarbledAndForeignBuffers) {
  const auto bytes = encode_packet(sample_packet());
  for (size_t cut = 0; cut < bytes.size(); ++cut) {
    const std::string e = decode_error({bytes.data(), cut});
    EXPECT_EQ(e.rfind("rank 1: ", 0), 0u) << "cut at " << cut << ": " << e;
  }
  auto longer = bytes;
  longer.push_back(0);
  EXPECT_EQ(decode_error(longer), "rank 1: work packet has 1 bytes after its last entry");
  auto foreign = bytes;
  foreign[0] = 'X';
  EXPECT_EQ(decode_error(foreign), "rank 1: not a regist3r-vk work packet");
  auto version = bytes;
  version[8] = 9;
  EXPECT_EQ(decode_error(version), "rank 1: work packet version 9, this build reads version 1");
}

// Child side of the two-rank tests: runs only under mpirun.
TEST(MpiChild, Exchange) {
  if (!r3::test::under_mpirun()) GTEST_SKIP() << "runs under mpirun (MpiSession.TwoRanksExchangePackets starts it)";
  MpiSession& mpi = MpiSession::get();
  ASSERT_EQ(mpi.size(), 2);
  if (mpi.rank() == 0) {
    mpi.send(1, 7, encode_packet(sample_packet()));
    const WorkPacket reply = decode_packet(mpi.receive(1, 8), "rank 1");
    EXPECT_EQ(reply.at("sum").floats, (std::vector<float>{float(183 + 61)}));
  } else {
    const WorkPacket got = decode_packet(mpi.receive(0, 7), "rank 0");
    EXPECT_EQ(got.entries, sample_packet().entries);
    WorkPacket reply;
    reply.add_floats("sum", -1, std::vector<float>{float(got.at("pts3d", 17).floats.size() + got.at("conf_in", 17).floats.size())});
    mpi.send(0, 8, encode_packet(reply));
  }
}

TEST(MpiChild, RankOneFails) {
  if (!r3::test::under_mpirun()) GTEST_SKIP() << "runs under mpirun (MpiSession.AFailingRankEndsTheJob starts it)";
  MpiSession& mpi = MpiSession::get();
  if (mpi.rank() == 1) mpi.abort("the registration failed: out of device memory");
  mpi.receive(1, 9);  // never comes: the abort ends rank 0 too
  ADD_FAILURE() << "rank 0 survived rank 1's abort";
}

TEST(MpiSession, OneProcessIsAJobOfOne) {
  if (r3::test::under_mpirun()) GTEST_SKIP();
  MpiSession& mpi = MpiSession::get();
  EXPECT_EQ(mpi.rank(), 0);
  EXPECT_EQ(mpi.size(), 1);
  EXPECT_FALSE(mpi.distributed());
  EXPECT_THROW(mpi.send(1, 1, {}), Error);
}

TEST(MpiSession, TwoRanksExchangePackets) {
  if (r3::test::under_mpirun()) GTEST_SKIP();
  R3_REQUIRE_MPIRUN();
  const auto r = run_two_ranks("MpiChild.Exchange");
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("[  PASSED  ] 1 test."), std::string::npos) << r.output;
}

TEST(MpiSession, AFailingRankEndsTheJob) {
  if (r3::test::under_mpirun()) GTEST_SKIP();
  R3_REQUIRE_MPIRUN();
  const auto r = run_two_ranks("MpiChild.RankOneFails");
  EXPECT_NE(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("rank 1: the registration failed: out of device memory"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("rank 0 survived"), std::string::npos) << r.output;
}
