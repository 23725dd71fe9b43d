// Hostile and broken checkpoints: every one is an r3::Error with a reason,
// never a crash, a hang, a huge allocation or an executed command.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "model/checkpoint/checkpoint.h"
#include "model/checkpoint/pth_file.h"
#include "model/checkpoint/pth_zip.h"
#include "model/checkpoint/safetensors.h"
#include "tests/checkpoint_fixtures.h"

using namespace r3;
namespace fs = std::filesystem;

namespace {

std::string load_error(const std::string& path) {
  try {
    load_checkpoint(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// A stored-entry .pth around the given pickle, with one 16-float storage "0".
std::string write_pth_with_pickle(const std::string& path, const PickleEmitter& p) {
  std::vector<float> storage(16, 1.0f);
  ZipWriter z(path);
  z.add("archive/data.pkl", std::span<const std::byte>(p.bytes));
  z.add("archive/data/0", std::span(reinterpret_cast<const std::byte*>(storage.data()), storage.size() * 4));
  z.add("archive/version", std::string("3\n"));
  z.finish();
  return path;
}

uint32_t u32_at(const std::vector<std::byte>& b, size_t off) {
  uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = v << 8 | uint32_t(b[off + size_t(i)]);
  return v;
}
void put_u32(std::vector<std::byte>& b, size_t off, uint32_t v) {
  for (int i = 0; i < 4; ++i) b[off + size_t(i)] = std::byte((v >> (8 * i)) & 0xff);
}
size_t eocd_of(const std::vector<std::byte>& b) {
  for (size_t off = b.size() - 22;; --off)
    if (u32_at(b, off) == 0x06054b50) return off;
}

class Hostile : public ::testing::Test {
 protected:
  void SetUp() override { dir = test::scratch_dir("hostile"); }
  void TearDown() override { fs::remove_all(dir); }
  std::string dir;
};

}  // namespace

TEST_F(Hostile, PickleCallingSystemOrEvalIsRefused) {
  const std::string marker = dir + "/pwned";
  const std::pair<const char*, const char*> calls[] = {{"os", "system"}, {"posix", "system"}, {"builtins", "eval"},
                                                       {"builtins", "exec"}, {"subprocess", "check_call"}};
  for (auto [module, name] : calls) {
    const std::string full = std::string(module) + "." + name;
    SCOPED_TRACE(full);
    // The payload sits where a tensor would: inside ckpt['model'], after a valid entry.
    PickleEmitter p;
    p.proto(2).empty_dict().mark().str("model").global("collections", "OrderedDict").empty_tuple().reduce().mark();
    test::emit_tensor_item(p, "w", "0", 16, 0, {16});
    p.str("evil").global(module, name).str("touch " + marker).tuple1().reduce();
    p.setitems().str("args").global("argparse", "Namespace").empty_tuple().newobj().empty_dict().str("model")
        .str(test::tiny_constructor(false)).setitem().build().setitems().stop();
    const std::string msg = load_error(write_pth_with_pickle(dir + "/evil.pth", p));
    EXPECT_NE(msg.find("refusing global '" + full + "'"), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "one-line reason";
  }
  EXPECT_FALSE(fs::exists(marker)) << "a command ran";
}

TEST_F(Hostile, TruncatedFilesFailCleanly) {
  const std::string good = test::write_tiny_pth(dir, false);
  const auto bytes = test::read_bytes(good);
  ASSERT_NO_THROW(load_checkpoint(good));
  // 400 cut points over the whole file plus every offset in the last 100 bytes (the directory's end).
  std::vector<size_t> cuts;
  for (size_t i = 0; i < 400; ++i) cuts.push_back(bytes.size() * i / 400);
  for (size_t i = 1; i <= 100; ++i) cuts.push_back(bytes.size() - i);
  const std::string cut_path = dir + "/cut.pth";
  for (size_t n : cuts) {
    test::write_bytes(cut_path, std::vector<std::byte>(bytes.begin(), bytes.begin() + std::ptrdiff_t(n)));
    EXPECT_FALSE(load_error(cut_path).empty()) << "cut at " << n;
  }
  // The same for a converted safetensors file.
  const Checkpoint c = load_checkpoint(good);
  save_checkpoint_safetensors(c, dir + "/t.safetensors", false);
  const auto st = test::read_bytes(dir + "/t.safetensors");
  for (size_t i = 0; i < 300; ++i) {
    const size_t n = st.size() * i / 300;
    test::write_bytes(dir + "/cut.safetensors", std::vector<std::byte>(st.begin(), st.begin() + std::ptrdiff_t(n)));
    EXPECT_FALSE(load_error(dir + "/cut.safetensors").empty()) << "cut at " << n;
  }
}

TEST_F(Hostile, WrongZipDirectory) {
  const auto bytes = test::read_bytes(test::write_tiny_pth(dir, false));
  const size_t eocd = eocd_of(bytes);
  const uint32_t cd = u32_at(bytes, eocd + 16);
  const std::string path = dir + "/bad.pth";
  for (uint32_t wrong : {cd + 1, cd - 1, 0u, 0xfffffff0u, uint32_t(bytes.size())}) {
    auto b = bytes;
    put_u32(b, eocd + 16, wrong);
    test::write_bytes(path, b);
    EXPECT_NE(load_error(path).find("zip"), std::string::npos) << wrong << ": " << load_error(path);
  }
  {  // An entry count the directory cannot hold.
    auto b = bytes;
    b[eocd + 10] = std::byte(0xfe);
    b[eocd + 11] = std::byte(0xff);
    test::write_bytes(path, b);
    EXPECT_NE(load_error(path).find("entries"), std::string::npos) << load_error(path);
  }
  {  // The first entry's local header offset pointing into data.
    auto b = bytes;
    put_u32(b, cd + 42, 7);
    test::write_bytes(path, b);
    EXPECT_NE(load_error(path).find("not a local header"), std::string::npos) << load_error(path);
  }
  {  // A compressed (deflate) entry is refused by name.
    auto b = bytes;
    b[cd + 10] = std::byte(8);
    test::write_bytes(path, b);
    EXPECT_NE(load_error(path).find("compressed"), std::string::npos) << load_error(path);
  }
  {  // Not a zip at all, and an empty file.
    test::write_bytes(path, std::vector<std::byte>(100, std::byte('P')));
    EXPECT_FALSE(load_error(path).empty());
    test::write_bytes(path, {});
    EXPECT_FALSE(load_error(path).empty());
  }
}

TEST_F(Hostile, StorageShorterThanItsTensor) {
  auto pickle_with = [&](int64_t storage_numel, int64_t offset, std::vector<int64_t> shape, std::vector<int64_t> stride) {
    PickleEmitter p;
    p.proto(2).empty_dict().mark().str("model").global("collections", "OrderedDict").empty_tuple().reduce().mark();
    test::emit_tensor_item(p, "w", "0", storage_numel, offset, shape, stride);
    p.setitems().setitems().stop();
    return p;
  };
  auto read_error = [&](const PickleEmitter& p) {
    try {
      read_pth(write_pth_with_pickle(dir + "/s.pth", p));
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  ASSERT_EQ(read_error(pickle_with(16, 0, {16}, {})), "");
  // The storage declares more elements than its entry holds (16 floats).
  EXPECT_NE(read_error(pickle_with(17, 0, {17}, {})).find("declares 17 elements"), std::string::npos);
  // The tensor reads past its storage: by size, by offset, by stride.
  EXPECT_NE(read_error(pickle_with(16, 0, {17}, {})).find("storage only"), std::string::npos);
  EXPECT_NE(read_error(pickle_with(16, 8, {9}, {})).find("past the end"), std::string::npos);
  EXPECT_NE(read_error(pickle_with(16, 0, {4, 4}, {5, 1})).find("past the end"), std::string::npos);
  EXPECT_EQ(read_error(pickle_with(16, 16, {0}, {})), "");  // an empty tensor reads nothing
  // Absurd shapes and strides never allocate: stride-0 broadcast of one float to 2^40 elements,
  // huge dims, overflowing products, negative values.
  EXPECT_FALSE(read_error(pickle_with(16, 0, {int64_t(1) << 40}, {0})).empty());
  EXPECT_NE(read_error(pickle_with(16, 0, {int64_t(1) << 41}, {1})).find("absurd"), std::string::npos);
  EXPECT_NE(read_error(pickle_with(16, 0, {int64_t(1) << 30, int64_t(1) << 30}, {1, 1})).find("absurd"), std::string::npos);
  EXPECT_NE(read_error(pickle_with(16, 0, {4}, {int64_t(1) << 62})).find("past the end"), std::string::npos);
  EXPECT_NE(read_error(pickle_with(16, 0, {-4}, {1})).find("negative"), std::string::npos);
  EXPECT_NE(read_error(pickle_with(16, -1, {4}, {1})).find("negative"), std::string::npos);
  EXPECT_NE(read_error(pickle_with(int64_t(1) << 60, 0, {4}, {1})).find("declares"), std::string::npos);
  // A storage key without an entry.
  PickleEmitter p;
  p.proto(2).empty_dict().mark().str("model").global("collections", "OrderedDict").empty_tuple().reduce().mark();
  test::emit_tensor_item(p, "w", "../../etc/passwd", 4, 0, {4});
  p.setitems().setitems().stop();
  EXPECT_NE(read_error(p).find("has no entry"), std::string::npos);
}

TEST_F(Hostile, SafetensorsHeaders) {
  auto st_bytes = [](const std::string& header, size_t data_size) {
    std::vector<std::byte> b(8 + header.size() + data_size, std::byte(0));
    uint64_t n = header.size();
    for (int i = 0; i < 8; ++i) b[size_t(i)] = std::byte((n >> (8 * i)) & 0xff);
    std::memcpy(b.data() + 8, header.data(), header.size());
    return b;
  };
  auto parse_error = [&](const std::string& header, size_t data_size = 64) {
    auto b = st_bytes(header, data_size);
    try {
      SafetensorsFile::parse("h.safetensors", nullptr, b.data(), b.size());
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  ASSERT_EQ(parse_error(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,16]},"b":{"dtype":"F16","shape":[2],"data_offsets":[16,20]}})"), "");
  EXPECT_NE(parse_error(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,16]},"b":{"dtype":"F32","shape":[4],"data_offsets":[8,24]}})").find("overlap"), std::string::npos);
  EXPECT_NE(parse_error(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[60,76]}})").find("outside"), std::string::npos);
  EXPECT_NE(parse_error(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[16,0]}})").find("outside"), std::string::npos);
  EXPECT_NE(parse_error(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,12]}})").find("needs 16"), std::string::npos);
  EXPECT_NE(parse_error(R"({"a":{"dtype":"F32","shape":[1099511627776,1099511627776],"data_offsets":[0,16]}})").find("absurd"), std::string::npos);
  EXPECT_NE(parse_error(R"({"a":{"dtype":"F32","shape":[-4],"data_offsets":[0,16]}})").find("negative"), std::string::npos);
  EXPECT_NE(parse_error(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,18446744073709551615]}})").find("outside"), std::string::npos);
  EXPECT_NE(parse_error(R"({"a":{"dtype":"Q8","shape":[4],"data_offsets":[0,16]}})").find("dtype"), std::string::npos);
  EXPECT_NE(parse_error(R"({"a":{"dtype":"F32","shape":[4]}})").find("needs"), std::string::npos);
  EXPECT_NE(parse_error(R"({"a": )").find("JSON"), std::string::npos);
  EXPECT_NE(parse_error(R"([1,2])").find("object"), std::string::npos);
  EXPECT_NE(parse_error(std::string(50000, '[') + std::string(50000, ']')).find("object"), std::string::npos);
  // A header length far beyond the file.
  std::vector<std::byte> b(16, std::byte(0xff));
  EXPECT_THROW(SafetensorsFile::parse("h", nullptr, b.data(), b.size()), Error);
}

TEST_F(Hostile, HostileConstructorAndConfig) {
  // A constructor string is data: code in it is refused, never evaluated.
  PickleEmitter p;
  p.proto(2).empty_dict().mark().str("model").global("collections", "OrderedDict").empty_tuple().reduce().mark();
  test::emit_tensor_item(p, "w", "0", 16, 0, {16});
  p.setitems().str("args").global("argparse", "Namespace").empty_tuple().newobj().empty_dict().str("model")
      .str("__import__('os').system('touch " + dir + "/pwned')").setitem().build().setitems().stop();
  EXPECT_NE(load_error(write_pth_with_pickle(dir + "/c.pth", p)).find("model constructor"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir + "/pwned"));
  // A model folder whose config.json is broken.
  fs::create_directories(dir + "/hf");
  const Checkpoint c = load_checkpoint(test::write_tiny_pth(dir, false));
  save_checkpoint_safetensors(c, dir + "/hf/model.safetensors", false);
  test::write_bytes(dir + "/hf/config.json", {std::byte('{')});
  // Our own metadata wins over a config.json beside the file, but a folder reads config.json.
  EXPECT_NE(load_error(dir + "/hf").find("config.json"), std::string::npos) << load_error(dir + "/hf");
  EXPECT_EQ(load_error(dir + "/hf/model.safetensors"), "");
}

TEST_F(Hostile, Zip64EndRecordsAreRead) {
  // Rewrite a small archive's end as a zip64 writer would: saturated fields in the classic record,
  // the real values in a zip64 end record found through its locator.
  const std::string good = test::write_tiny_pth(dir, false);
  auto b = test::read_bytes(good);
  const size_t eocd = eocd_of(b);
  const uint64_t count = uint64_t(b[eocd + 10]) | uint64_t(b[eocd + 11]) << 8;
  const uint64_t cd_size = u32_at(b, eocd + 12), cd_off = u32_at(b, eocd + 16);
  b.resize(eocd);
  auto le = [&](uint64_t v, int n) { for (int i = 0; i < n; ++i) b.push_back(std::byte((v >> (8 * i)) & 0xff)); };
  const uint64_t z64 = b.size();
  le(0x06064b50, 4); le(44, 8); le(45, 2); le(45, 2); le(0, 4); le(0, 4);
  le(count, 8); le(count, 8); le(cd_size, 8); le(cd_off, 8);
  le(0x07064b50, 4); le(0, 4); le(z64, 8); le(1, 4);
  le(0x06054b50, 4); le(0, 4); le(0xffff, 2); le(0xffff, 2); le(0xffffffff, 4); le(0xffffffff, 4); le(0, 2);
  test::write_bytes(dir + "/z64.pth", b);
  const Checkpoint c = load_checkpoint(dir + "/z64.pth");
  EXPECT_EQ(c.desc, load_checkpoint(good).desc);
  // A saturated record without its locator is refused.
  auto broken = b;
  put_u32(broken, z64 + 56, 0);
  test::write_bytes(dir + "/z64b.pth", broken);
  EXPECT_NE(load_error(dir + "/z64b.pth").find("zip64"), std::string::npos) << load_error(dir + "/z64b.pth");
}

// The numpy vocabulary of the unpickler (the ASMK codebook) stays out of
// torch checkpoints: a .pth whose pickle names numpy's reconstruct is refused,
// and a retrieval checkpoint's args fields that are not literals are dropped,
// never interpreted.
TEST_F(Hostile, NumpyGlobalsAreRefusedInACheckpoint) {
  PickleEmitter p;
  p.proto(2).empty_dict().str("model").global("numpy.core.multiarray", "_reconstruct").global("numpy", "ndarray");
  p.integer(0).tuple1().str("b").tuple3().reduce().setitem().stop();
  const std::string path = write_pth_with_pickle(dir + "/numpy.pth", p);
  const std::string msg = load_error(path);
  EXPECT_NE(msg.find("refusing global 'numpy.core.multiarray._reconstruct'"), std::string::npos) << msg;
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
}

TEST_F(Hostile, ArgsKeepOnlyLiterals) {
  PickleEmitter p;
  p.proto(2).empty_dict().str("model").empty_dict().setitem();
  p.str("args").global("argparse", "Namespace").empty_tuple().newobj().empty_dict();
  p.str("nfeat").integer(300).setitem();
  p.str("hdims").str("1024").setitem();
  p.str("nested").empty_dict().setitem();  // not a literal: left out
  p.build().setitem().stop();
  const PthContents c = read_pth(write_pth_with_pickle(dir + "/args.pth", p));
  ASSERT_EQ(c.args.size(), 2u);
  EXPECT_EQ(c.args[0].first, "nfeat");
  EXPECT_EQ(c.args[0].second.i, 300);
  EXPECT_EQ(c.args[1].second.s, "1024");
}
