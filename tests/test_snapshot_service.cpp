// VTK snapshots through the service, with real processes on loopback (service_fixture.hpp): a
// triaxial job submitted with --snapshots gives, through `demctl results ID --snapshots DIR`, the
// same bytes as `demctl run --out` writes in DIR/snapshots; PutSnapshot with a lease that is not
// current is refused; bad --snapshots values exit 2 naming the flag, before any work.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "dem/v1/dem.grpc.pb.h"
#include "service_fixture.hpp"
#include "sweep_expand.hpp"

namespace {

using namespace service_test;

const std::vector<std::string> kSnap = {"--rd", "50", "--sigma3", "20", "--snapshots", "0,0.2,0.5"};
const std::vector<std::string> kFiles = {"particles_0000.vtp", "walls_0000.vtp", "particles_0001.vtp",
                                         "walls_0001.vtp",     "particles_0002.vtp", "walls_0002.vtp",
                                         "snapshots.pvd"};

class SnapshotServiceTest : public ServiceTest {};

TEST_F(SnapshotServiceTest, ResultsSnapshotsAreTheBytesOfRun) {
  const auto t0 = std::chrono::steady_clock::now();
  start_server();
  start_workers(1);
  const long id = submit(cat(cat({"triaxial"}, kSmall), kSnap));

  // The same spec in-process meanwhile (one thread: results do not depend on it).
  const fs::path run_dir = root_ / "run";
  const Result run = demctl(cat(cat(cat({"run", "triaxial"}, kSmall), kSnap), {"--threads", "1", "--out", run_dir.string()}),
                            120s);
  ASSERT_EQ(run.code, 0) << run.err;
  const json result = json::parse(read_text(run_dir / "result.json"));
  ASSERT_EQ(result.at("snapshots").size(), 3u);
  EXPECT_EQ(result.at("snapshots_pvd"), "snapshots/snapshots.pvd");
  EXPECT_EQ(result.at("snapshots")[1].at("particles"), "snapshots/particles_0001.vtp");
  EXPECT_EQ(result.at("snapshots")[1].at("eps1_target_percent"), 0.2);
  EXPECT_GE(result.at("snapshots")[2].at("eps1_percent").get<double>(), 0.5);
  EXPECT_EQ(result.at("units").at("snapshots[].eps1_percent"), "%");

  wait_job(id, [](const json& j) { return j.at("state") == "succeeded" || j.at("state") == "failed"; }, 180s);
  ASSERT_EQ(show(id).at("state"), "succeeded");
  const fs::path svc_dir = root_ / "svc" / "snaps";
  const Result got = demctl({"results", std::to_string(id), "--snapshots", svc_dir.string()});
  ASSERT_EQ(got.code, 0) << got.err;
  EXPECT_NE(got.err.find("wrote 3 of 3 snapshots"), std::string::npos) << got.err;
  for (const std::string& f : kFiles) {
    const std::string mine = read_text(run_dir / "snapshots" / f);
    EXPECT_FALSE(mine.empty()) << f;
    EXPECT_TRUE(mine == read_text(svc_dir / f)) << f << " differs between run and the service";
  }
  EXPECT_NE(read_text(svc_dir / "snapshots.pvd").find("timestep=\"0.2\" group=\"\" part=\"0\" file=\"particles_0001.vtp\""),
            std::string::npos);
  // With --format too, both; a job without snapshots: exit 2 naming the flag.
  const Result both = demctl({"results", std::to_string(id), "--snapshots", svc_dir.string(), "--format", "csv"});
  EXPECT_EQ(both.code, 0) << both.err;
  EXPECT_EQ(both.out, read_text(run_dir / "samples.csv"));
  const long plain = submit(cat({"triaxial"}, cat(kSmall, {"--rd", "50", "--sigma3", "20"})));
  const Result none = demctl({"results", std::to_string(plain), "--snapshots", (root_ / "none").string()});
  EXPECT_EQ(none.code, 2);
  EXPECT_NE(none.err.find("--snapshots"), std::string::npos) << none.err;
  std::printf("service and run: %.1f s\n", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
}

// The lease of a job that has ended (or any other id) is not current: FAILED_PRECONDITION, nothing stored.
TEST_F(SnapshotServiceTest, PutSnapshotNeedsTheCurrentLease) {
  start_server();
  start_workers(1);
  const long id = submit(cat(cat({"triaxial"}, kSmall), {"--rd", "50", "--sigma3", "20", "--snapshots", "0"}));
  wait_job(id, [](const json& j) { return j.at("state") == "succeeded" || j.at("state") == "failed"; }, 180s);
  auto channel = grpc::CreateChannel(address_, grpc::InsecureChannelCredentials());
  auto stub = dem::v1::WorkerService::NewStub(channel);
  dem::v1::PutSnapshotRequest req;
  req.set_lease_id("0123456789abcdef0123456789abcdef");
  dem::v1::Snapshot& s = *req.mutable_snapshot();
  s.set_job_id(id);
  s.set_index(0);
  s.set_eps1_target(0.0);
  s.set_particles_vtp("forged");
  s.set_walls_vtp("forged");
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  dem::v1::PutSnapshotResponse resp;
  const grpc::Status status = stub->PutSnapshot(&ctx, req, &resp);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << status.error_message();
  EXPECT_NE(status.error_message().find("is not current"), std::string::npos) << status.error_message();
  const fs::path dir = root_ / "snaps";
  const Result got = demctl({"results", std::to_string(id), "--snapshots", dir.string()});
  ASSERT_EQ(got.code, 0) << got.err;
  EXPECT_EQ(read_text(dir / "particles_0000.vtp").find("forged"), std::string::npos);
  EXPECT_NE(read_text(dir / "particles_0000.vtp").find("<VTKFile type=\"PolyData\""), std::string::npos);
}

// No server needed: the flag is checked before anything runs or is sent.
TEST_F(SnapshotServiceTest, BadSnapshotValuesExitTwoNamingTheFlag) {
  address_ = "127.0.0.1:" + std::to_string(closed_port());
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"-1", "out of range"}, {"0,0.6", "out of range"}, {"0.2,0.1", "does not follow"},
      {"0.1,0.1", "does not follow"}, {"0,abc", "is not a number"}, {"0,", "empty item"}};
  for (const std::string cmd : {"run", "submit"}) {
    for (const auto& [value, why] : bad) {
      std::vector<std::string> args = cat(cat({cmd, "triaxial"}, kSmall), {"--rd", "50", "--sigma3", "20", "--snapshots", value});
      if (cmd == std::string("run")) args = cat(args, {"--out", (root_ / "never").string()});
      const Result r = demctl(args);
      EXPECT_EQ(r.code, 2) << cmd << " --snapshots " << value << ": " << r.err;
      EXPECT_NE(r.err.find("--snapshots = " + value + ": allowed"), std::string::npos) << r.err;
      EXPECT_NE(r.err.find(why), std::string::npos) << r.err;
    }
  }
  EXPECT_FALSE(fs::exists(root_ / "never" / "result.json"));
}

// A sweep takes --snapshots as one list for every job, not as an axis (like --cycles).
TEST(SnapshotSweep, SnapshotsAreNotASweepAxis) {
  demctl::FlagTexts flags;
  flags.text = {{"--rd", "40,50"}, {"--snapshots", "0,0.1,0.2"}};
  flags.given = {"--rd", "--snapshots"};
  const std::vector<demctl::FlagTexts> jobs = demctl::expand_sweep(flags);
  ASSERT_EQ(jobs.size(), 2u);
  for (const demctl::FlagTexts& j : jobs) EXPECT_EQ(j.text.at("--snapshots"), "0,0.1,0.2");
  EXPECT_EQ(demctl::swept_flags(flags), std::vector<std::string>{"--rd"});
  flags.text["--snapshots"] = "0;1";
  EXPECT_THROW(demctl::expand_sweep(flags), demctl::UsageError);
}

}  // namespace
