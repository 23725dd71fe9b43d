// pipeline/run: the SHA-256 digests, the run manifest and its differences, the
// memory-mapped per-image result store (reopened, killed mid-write, released,
// dropped from memory, refused when it does not fit the run, byte fields),
// ImageRecords on the heap and in a store, the kept affinity, and DIR.partial.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "core/error.h"
#include "pipeline/run/affinity_file.h"
#include "pipeline/run/file_digest.h"
#include "pipeline/run/image_records.h"
#include "pipeline/run/image_result_store.h"
#include "pipeline/run/partial_run.h"
#include "pipeline/run/run_manifest.h"
#include "tests/support/cli_run.h"
#include "tests/support/errors.h"

namespace fs = std::filesystem;
using namespace r3;

namespace {

class RunState : public r3::test::ScratchDirTest {
 protected:
  RunState() : ScratchDirTest("r3_run_state_") {}
  std::string write(const std::string& name, const std::string& bytes) {
    const auto p = tmp_ / name;
    std::ofstream(p, std::ios::binary) << bytes;
    return p.string();
  }
};

// Host memory this process has resident (kB), from /proc/self/status.
long resident_kb() {
  std::ifstream in("/proc/self/status");
  std::string key;
  long v = -1;
  while (in >> key) {
    if (key == "VmRSS:") {
      in >> v;
      return v;
    }
    in.ignore(1 << 12, '\n');
  }
  return v;
}

}  // namespace

TEST_F(RunState, Sha256MatchesKnownDigestsAndSha256sum) {
  EXPECT_EQ(sha256_hex({}), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  const std::string abc = "abc";
  EXPECT_EQ(sha256_hex({reinterpret_cast<const uint8_t*>(abc.data()), abc.size()}),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  // A file across several read blocks against coreutils' sha256sum.
  std::string bytes(3 * (1 << 20) + 17, '\0');
  std::mt19937 rng(5);
  for (auto& c : bytes) c = char(rng());
  const std::string path = write("blob.bin", bytes);
  const std::string cmd = "sha256sum '" + path + "' > '" + (tmp_ / "sum.txt").string() + "'";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  std::string expected;
  std::ifstream(tmp_ / "sum.txt") >> expected;
  EXPECT_EQ(sha256_file_hex(path), expected);
  EXPECT_EQ(sha256_hex({reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()}), expected);
  EXPECT_NE(r3::test::error_of([&] { sha256_file_hex((tmp_ / "missing.jpg").string()); }).find("missing.jpg"),
            std::string::npos);
}

TEST_F(RunState, ManifestRoundTripsAndNamesEveryDifference) {
  RunManifest m;
  m.images = {describe_image_file(write("a.jpg", "aaaa")), describe_image_file(write("b.jpg", "bbbb")),
              describe_image_file(write("c.jpg", "cccc"))};
  m.checkpoints = {describe_file(write("d.pth", "dust3r"), "dust3r"), describe_file(write("r.pth", "regist3r"), "regist3r")};
  m.settings = {{"size", "224"}, {"tree", "MST"}};
  EXPECT_EQ(m.images[1].name, "b.jpg");
  EXPECT_EQ(m.images[1].size, 4u);
  const std::string path = (tmp_ / "manifest.json").string();
  write_manifest(path, m);
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  const RunManifest back = read_manifest(path);
  EXPECT_EQ(back.images, m.images);
  EXPECT_EQ(back.checkpoints, m.checkpoints);
  EXPECT_EQ(back.settings, m.settings);
  EXPECT_TRUE(manifest_differences(back, m).empty());

  RunManifest now = m;
  now.images[1] = describe_image_file(write("b.jpg", "BBBB"));  // same size, new bytes
  now.images[2] = describe_image_file(write("c.jpg", "cc"));
  now.checkpoints[1] = describe_file(write("r2.pth", "another regist3r"), "regist3r");
  now.settings["size"] = "512";
  now.settings["compress"] = "1";
  const auto d = manifest_differences(m, now);
  ASSERT_EQ(d.size(), 5u) << ::testing::PrintToString(d);
  EXPECT_EQ(d[0], "image 1 (b.jpg): its contents changed (same size, another SHA-256)");
  EXPECT_EQ(d[1], "image 2 (c.jpg): 4 bytes in the partial run, 2 bytes now");
  EXPECT_NE(d[2].find("checkpoint regist3r: another file"), std::string::npos) << d[2];
  EXPECT_EQ(d[3], "setting compress: (unset) in the partial run, 1 now");
  EXPECT_EQ(d[4], "setting size: 224 in the partial run, 512 now");

  RunManifest fewer = m;
  fewer.images.pop_back();
  fewer.images[0].name = "z.jpg";
  fewer.checkpoints.pop_back();
  const auto e = manifest_differences(m, fewer);
  ASSERT_EQ(e.size(), 3u) << ::testing::PrintToString(e);
  EXPECT_EQ(e[0], "images: 3 in the partial run, 2 now");
  EXPECT_EQ(e[1], "image 0: a.jpg in the partial run, z.jpg now");
  EXPECT_NE(e[2].find("checkpoint regist3r: in the partial run"), std::string::npos) << e[2];
}

TEST_F(RunState, MalformedManifestsNameTheFileAndKey) {
  RunManifest m;
  m.images = {describe_image_file(write("a.jpg", "aaaa"))};
  std::string good = manifest_json(m);
  EXPECT_NO_THROW(parse_manifest(good, "m.json"));
  auto without = [&](const std::string& key) {
    auto j = good;
    const auto at = j.find("\"" + key + "\"");
    EXPECT_NE(at, std::string::npos);
    j.replace(at, key.size() + 2, "\"x" + key + "\"");
    return j;
  };
  EXPECT_EQ(r3::test::error_of([&] { parse_manifest(without("settings"), "m.json"); }), "m.json: the manifest has no key 'settings'");
  EXPECT_EQ(r3::test::error_of([&] { parse_manifest(without("sha256"), "m.json"); }), "m.json: images[0] has no key 'sha256'");
  EXPECT_NE(r3::test::error_of([&] { parse_manifest("{\"images\": ", "m.json"); }).find("m.json: not a run manifest"),
            std::string::npos);
  EXPECT_EQ(r3::test::error_of([&] { parse_manifest("{}", "m.json"); }), "m.json: not a regist3r-vk run manifest");
  auto v2 = good;
  v2.replace(v2.find("\"format_version\": 1"), 19, "\"format_version\": 2");
  EXPECT_EQ(r3::test::error_of([&] { parse_manifest(v2, "m.json"); }),
            "m.json: manifest format version 2, this build reads version 1");
  EXPECT_NE(r3::test::error_of([&] { read_manifest((tmp_ / "none.json").string()); }).find("none.json: cannot be read"),
            std::string::npos);
}

TEST_F(RunState, StoreKeepsCompleteRecordsAcrossReopening) {
  const std::string path = (tmp_ / "results.bin").string();
  const std::vector<StoreField> fields = {{"pts3d", 61 * 3}, {"conf", 61}};
  {
    auto store = ImageResultStore::create(path, 17, fields);
    store.set_durable(false);
    for (int64_t i = 0; i < 17; i += 2) {
      auto v = store.writable(0, i);
      for (size_t k = 0; k < v.size(); ++k) v[k] = float(i * 1000 + int64_t(k));
      store.mark_complete(0, i);
    }
    auto c = store.writable(1, 3);
    std::fill(c.begin(), c.end(), 7.f);  // written, never marked complete
  }
  auto store = ImageResultStore::open(path, 17, fields);
  for (int64_t i = 0; i < 17; ++i) {
    EXPECT_EQ(store.state(0, i), i % 2 == 0 ? RecordState::Complete : RecordState::Empty) << i;
    EXPECT_EQ(store.state(1, i), RecordState::Empty) << i;
    if (i % 2 == 0) {
      auto v = store.complete(0, i);
      ASSERT_EQ(v.size(), 183u);
      EXPECT_EQ(v[0], float(i * 1000));
      EXPECT_EQ(v[182], float(i * 1000 + 182));
    }
  }
  EXPECT_NE(r3::test::error_of([&] { store.complete(1, 3); }).find("the conf of image 3 is not complete"), std::string::npos);
  EXPECT_NE(r3::test::error_of([&] { store.field("features"); }).find("no field features"), std::string::npos);
  // Released: marked so, and writable again afterwards.
  store.release(0, 4);
  EXPECT_EQ(store.state(0, 4), RecordState::Released);
  auto again = store.writable(0, 4);
  std::fill(again.begin(), again.end(), 2.5f);
  store.mark_complete(0, 4);
  EXPECT_EQ(store.complete(0, 4)[100], 2.5f);
}

TEST_F(RunState, StoreRefusesWhatDoesNotFitTheRun) {
  const std::string path = (tmp_ / "results.bin").string();
  const std::vector<StoreField> fields = {{"pts3d", 12}, {"conf", 4}};
  ImageResultStore::create(path, 5, fields);
  EXPECT_NE(r3::test::error_of([&] { ImageResultStore::open(path, 6, fields); })
                .find("made for 5 images with fields pts3d [12], conf [4]; this run has 6 images"),
            std::string::npos);
  EXPECT_NE(r3::test::error_of([&] { ImageResultStore::open(path, 5, {{"pts3d", 12}}); }).find("made for 5 images"),
            std::string::npos);
  fs::resize_file(path, fs::file_size(path) - 100);
  EXPECT_NE(r3::test::error_of([&] { ImageResultStore::open(path, 5, fields); }).find("results.bin: truncated"),
            std::string::npos);
  const std::string other = write("other.bin", std::string(200, 'x'));
  EXPECT_EQ(r3::test::error_of([&] { ImageResultStore::open(other, 5, fields); }), other + ": not a regist3r-vk result store");
  EXPECT_NE(r3::test::error_of([&] { ImageResultStore::open((tmp_ / "none.bin").string(), 5, fields); }).find("none.bin: cannot be opened"),
            std::string::npos);
  // A folder that does not exist (as a read-only place, whoever runs the test).
  const std::string nowhere = (tmp_ / "no_such_dir" / "results.bin").string();
  EXPECT_NE(r3::test::error_of([&] { ImageResultStore::create(nowhere, 5, fields); }).find(nowhere + ": cannot be created"),
            std::string::npos);
}

TEST_F(RunState, ProcessKilledMidWriteLeavesOnlyCompleteRecordsComplete) {
  const std::string path = (tmp_ / "results.bin").string();
  const std::vector<StoreField> fields = {{"pts3d", 4096 * 3}};
  ImageResultStore::create(path, 9, fields);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    auto store = ImageResultStore::open(path, 9, fields);
    for (int64_t i = 0; i < 5; ++i) {
      auto v = store.writable(0, i);
      std::fill(v.begin(), v.end(), float(i + 1));
      store.mark_complete(0, i);
    }
    auto v = store.writable(0, 5);
    std::fill(v.begin(), v.begin() + 100, 99.f);  // half written when killed
    ::raise(SIGKILL);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
  auto store = ImageResultStore::open(path, 9, fields);
  for (int64_t i = 0; i < 9; ++i) {
    ASSERT_EQ(store.state(0, i), i < 5 ? RecordState::Complete : RecordState::Empty) << i;
    if (i < 5) {
      auto v = store.complete(0, i);
      EXPECT_EQ(v.front(), float(i + 1));
      EXPECT_EQ(v.back(), float(i + 1));
    }
  }
}

TEST_F(RunState, DroppedRecordsLeaveHostMemoryAndKeepTheirValues) {
  const std::string path = (tmp_ / "results.bin").string();
  constexpr int64_t kImages = 16, kValues = 1 << 20;  // 4 MiB a record, 64 MiB in all
  auto store = ImageResultStore::create(path, kImages, {{"pts3d", kValues}});
  store.set_durable(false);
  const long before = resident_kb();
  for (int64_t i = 0; i < kImages; ++i) {
    auto v = store.writable(0, i);
    for (int64_t k = 0; k < kValues; ++k) v[size_t(k)] = float(i) + float(k % 7);
    store.mark_complete(0, i);
  }
  const long filled = resident_kb();
  for (int64_t i = 0; i < kImages; ++i) store.drop_resident(0, i);
  const long dropped = resident_kb();
  std::printf("[ measured ] resident: %ld kB before, %ld filled, %ld after dropping\n", before, filled, dropped);
  EXPECT_GT(filled - before, 60 * 1024);
  EXPECT_LT(dropped - before, 4 * 1024);
  for (int64_t i = 0; i < kImages; ++i) EXPECT_EQ(store.complete(0, i)[12345], float(i) + float(12345 % 7)) << i;
}

namespace {

TEST_F(RunState, ByteFieldsHoldBytesAndRefuseFloatAccess) {
  const std::string path = (tmp_ / "pixels.bin").string();
  // 17x3 RGB pixels: 153 bytes, not a multiple of 4.
  auto store = ImageResultStore::create(path, 3, {{"rgb", 17 * 3 * 3, 1}, {"conf", 61}});
  auto out = store.writable_bytes(0, 2);
  ASSERT_EQ(out.size(), size_t(153));
  for (size_t k = 0; k < out.size(); ++k) out[k] = uint8_t(k * 7);
  store.mark_complete(0, 2);
  const auto back = store.complete_bytes(0, 2);
  for (size_t k = 0; k < back.size(); ++k) ASSERT_EQ(back[k], uint8_t(k * 7));
  EXPECT_NE(r3::test::error_of([&] { store.writable(0, 1); }).find("holds values of 1 bytes, read as 4"), std::string::npos);
  EXPECT_NE(r3::test::error_of([&] { store.complete_bytes(1, 0); }).find("holds values of 4 bytes, read as 1"),
            std::string::npos);
  EXPECT_NE(r3::test::error_of([&] { ImageResultStore::create(path + "2", 3, {{"half", 4, 2}}); })
                .find("float32 (4) or byte (1) values"),
            std::string::npos);
  // The same layout is reopened; another value size is another field.
  EXPECT_NO_THROW(ImageResultStore::open(path, 3, {{"rgb", 153, 1}, {"conf", 61}}));
  EXPECT_NE(r3::test::error_of([&] { ImageResultStore::open(path, 3, {{"rgb", 153, 4}, {"conf", 61}}); })
                .find("made for 3 images with fields rgb [153 bytes]"),
            std::string::npos);
}

TEST_F(RunState, HoldsCompleteRecordsOnlyForAStoreWithOne) {
  const std::string path = (tmp_ / "r.bin").string();
  EXPECT_FALSE(ImageResultStore::holds_complete_records(path));  // none
  EXPECT_FALSE(ImageResultStore::holds_complete_records(write("junk.bin", std::string(4096, 'x'))));
  {
    auto s = ImageResultStore::create(path, 5, {{"pts3d", 12}});
    EXPECT_FALSE(ImageResultStore::holds_complete_records(path));  // all empty
    s.writable(0, 4)[0] = 1.f;
    EXPECT_FALSE(ImageResultStore::holds_complete_records(path));  // written, not complete
    s.mark_complete(0, 4);
  }
  EXPECT_TRUE(ImageResultStore::holds_complete_records(path));
  fs::resize_file(path, 40);  // cut inside the header
  EXPECT_FALSE(ImageResultStore::holds_complete_records(path));
}

// ImageRecords behaves the same on the heap and in a store, and a store's
// records outlive the object (what --resume reads).
TEST_F(RunState, ImageRecordsOnTheHeapAndInAStoreAgree) {
  const std::string path = (tmp_ / "records.bin").string();
  auto store = std::make_shared<ImageResultStore>(ImageResultStore::create(path, 4, {{"pts3d", 61}, {"conf", 3}}));
  store->set_durable(false);
  ImageRecords heap(4), mapped(store, "pts3d");
  std::vector<float> v(61);
  for (size_t k = 0; k < v.size(); ++k) v[k] = float(k) * 0.25f - 3.f;
  for (ImageRecords* r : {&heap, &mapped}) {
    EXPECT_EQ(r->size(), 4u);
    EXPECT_FALSE(r->has(1));
    EXPECT_TRUE((*r)[1].empty());
    r->set(1, v);
    r->set(3, std::span<const float>(v));
    EXPECT_TRUE(r->has(1) && r->has(3) && !r->has(0));
    EXPECT_TRUE(same_values((*r)[1], v));
    r->drop_resident(1);
    EXPECT_TRUE(same_values((*r)[1], v));  // mapped in again
    r->release(3);
    EXPECT_FALSE(r->has(3));
    EXPECT_TRUE((*r)[3].empty());
  }
  EXPECT_FALSE(heap.was_released(3));
  EXPECT_TRUE(mapped.was_released(3));
  EXPECT_NE(r3::test::error_of([&] { mapped.set(0, std::vector<float>(60)); }).find("has 60 values, the store holds 61"),
            std::string::npos);
  EXPECT_NE(r3::test::error_of([&] { mapped.push_back(v); }).find("fixed number of images"), std::string::npos);
  EXPECT_NE(r3::test::error_of([&] { ImageRecords(store, "features"); }).find("no field features"), std::string::npos);
  // Another view of the same file sees what was set.
  auto again = std::make_shared<ImageResultStore>(ImageResultStore::open(path, 4, {{"pts3d", 61}, {"conf", 3}}));
  const ImageRecords reopened(again, "pts3d");
  EXPECT_TRUE(same_values(reopened[1], v));
  EXPECT_TRUE(reopened.was_released(3));
  EXPECT_FALSE(same_values(reopened[1], std::vector<float>(61, 0.f)));
  EXPECT_FALSE(same_values(reopened[1], std::span<const float>(v).first(60)));
}

TEST_F(RunState, AffinityFileRoundTripsAndRefusesWhatIsNotOne) {
  const std::string path = (tmp_ / "a.r3aff").string();
  EXPECT_FALSE(read_affinity_file(path, 3).has_value());  // none yet
  Eigen::MatrixXd a(3, 3);
  a << 1, 0.25, -1e-300, 0.25, 1, 0.5, 0.125, 0.5, 1;
  write_affinity_file(path, a);
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  const auto back = read_affinity_file(path, 3);
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(*back, a);  // bit for bit
  EXPECT_EQ(r3::test::error_of([&] { read_affinity_file(path, 4); }), path + ": an affinity of 3 images, this run has 4");
  fs::resize_file(path, 40);
  EXPECT_EQ(r3::test::error_of([&] { read_affinity_file(path, 3); }), path + ": truncated");
  EXPECT_EQ(r3::test::error_of([&] { read_affinity_file(write("b.r3aff", "not an affinity file"), 3); }),
            (tmp_ / "b.r3aff").string() + ": not an affinity file");
  EXPECT_NE(r3::test::error_of([&] { write_affinity_file((tmp_ / "none" / "a.r3aff").string(), a); })
                .find("cannot be created"),
            std::string::npos);
}

TEST_F(RunState, PartialRunStartsResumesFinishesAndKeepsWhatCanBeResumed) {
  const std::string out = (tmp_ / "scene").string();
  const std::string partial = out + ".partial";
  RunManifest m;
  m.images.push_back(describe_image_file(write("a.jpg", "aaaa")));
  m.settings["size"] = "224";
  {
    PartialRun run = PartialRun::start(out, m, false);
    EXPECT_EQ(run.folder(), fs::absolute(partial).string());
    EXPECT_FALSE(run.resumed());
    EXPECT_TRUE(fs::exists(fs::path(partial) / kRunManifestFile));
    EXPECT_FALSE(PartialRun::holds_results(partial));  // a manifest alone
    EXPECT_FALSE(run.keep_after_failure());             // removed: nothing to resume
    EXPECT_FALSE(fs::exists(partial));
  }
  PartialRun run = PartialRun::start(out, m, false);
  {
    auto s = ImageResultStore::create((fs::path(partial) / kResultStoreFile).string(), 1, {{"pts3d", 3}});
    s.writable(0, 0)[0] = 1.f;
    s.mark_complete(0, 0);
  }
  EXPECT_TRUE(PartialRun::holds_results(partial));
  EXPECT_TRUE(run.keep_after_failure());
  EXPECT_TRUE(fs::exists(partial));
  // A new run does not discard it, unless told to.
  EXPECT_NE(r3::test::error_of([&] { PartialRun::start(out, m, false); }).find("holds an interrupted run"),
            std::string::npos);
  RunManifest other = m;
  other.settings["size"] = "512";
  EXPECT_NE(r3::test::error_of([&] { PartialRun::resume(out, other); }).find("setting size: 224 in the partial run, 512 now"),
            std::string::npos);
  PartialRun resumed = PartialRun::resume(out, m);
  EXPECT_TRUE(resumed.resumed());
  { std::ofstream(fs::path(partial) / "scene.safetensors") << "the output"; }
  resumed.finish();
  EXPECT_FALSE(fs::exists(partial));
  EXPECT_TRUE(fs::exists(fs::path(out) / "scene.safetensors"));
  for (const char* f : {kRunManifestFile, kResultStoreFile, kPixelStoreFile, kAffinityFile})
    EXPECT_FALSE(fs::exists(fs::path(out) / f)) << f;
  EXPECT_NE(r3::test::error_of([&] { PartialRun::resume(out, m); }).find("nothing to resume"), std::string::npos);
  // Discarding an interrupted run on request.
  PartialRun again = PartialRun::start(out + "2", m, false);
  {
    auto s = ImageResultStore::create((fs::path(again.folder()) / kResultStoreFile).string(), 1, {{"pts3d", 3}});
    s.writable(0, 0)[0] = 1.f;
    s.mark_complete(0, 0);
  }
  PartialRun fresh = PartialRun::start(out + "2", m, true);
  EXPECT_FALSE(PartialRun::holds_results(fresh.folder()));
}

}  // namespace
