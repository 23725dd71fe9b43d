// Seeded random-mutation fuzzing of the checkpoint readers: the unpickler, the
// zip/.pth reader, the safetensors parser and the config parsers. Every input
// must either load or fail with r3::Error; any other exception (bad_alloc under
// the address-space limit set here, for instance) or a crash fails the test.
// R3_FUZZ_ITERATIONS scales the run (default: a few seconds in CI).
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <cstdlib>
#include <functional>
#include <random>

#include "model/architecture/model_config.h"
#include "model/checkpoint/checkpoint.h"
#include "model/checkpoint/pickle.h"
#include "model/checkpoint/pth_file.h"
#include "model/checkpoint/pth_zip.h"
#include "model/checkpoint/safetensors.h"
#include "tests/checkpoint_fixtures.h"
#include "tests/support/golden.h"

using namespace r3;

namespace {

int iterations(int def) {
  const char* e = std::getenv("R3_FUZZ_ITERATIONS");
  return e && *e ? std::max(1, std::atoi(e)) : def;
}

// Caps the address space so that an absurd allocation throws instead of succeeding.
struct AddressSpaceLimit {
  rlimit old{};
  AddressSpaceLimit() {
    getrlimit(RLIMIT_AS, &old);
#if defined(__SANITIZE_ADDRESS__)
    return;  // the sanitizer reserves terabytes of shadow memory and catches overflows itself
#endif
    rlimit r = old;
    r.rlim_cur = std::min<rlim_t>(old.rlim_max, rlim_t(4) << 30);
    setrlimit(RLIMIT_AS, &r);
  }
  ~AddressSpaceLimit() { setrlimit(RLIMIT_AS, &old); }
};

std::vector<std::byte> mutate(const std::vector<std::byte>& in, std::mt19937_64& rng, size_t focus_end) {
  std::vector<std::byte> b = in;
  auto pick = [&](size_t n) { return n ? size_t(rng() % n) : 0; };
  static const uint8_t interesting[] = {0x00, 0x01, 0x7f, 0x80, 0xff, '(', ')', '.', 'R', 'c', 'X', 'q', 'h', 'u', 't', 0x8c, 0x93, 0x95};
  const int edits = 1 + int(rng() % 4);
  for (int e = 0; e < edits && !b.empty(); ++e) {
    const size_t region = std::min(focus_end, b.size());
    const size_t at = pick(region);
    switch (rng() % 7) {
      case 0: b[at] ^= std::byte(1u << (rng() % 8)); break;
      case 1: b[at] = std::byte(interesting[pick(sizeof interesting)]); break;
      case 2: b[at] = std::byte(rng() & 0xff); break;
      case 3: b.erase(b.begin() + std::ptrdiff_t(at), b.begin() + std::ptrdiff_t(std::min(b.size(), at + 1 + pick(8)))); break;
      case 4: b.insert(b.begin() + std::ptrdiff_t(at), std::byte(interesting[pick(sizeof interesting)])); break;
      case 5: {  // overwrite 4 bytes with a length-like value
        const uint32_t v = rng() % 2 ? uint32_t(rng()) : uint32_t(rng() % 1024);
        for (int k = 0; k < 4 && at + size_t(k) < b.size(); ++k) b[at + size_t(k)] = std::byte((v >> (8 * k)) & 0xff);
        break;
      }
      case 6: b.resize(pick(b.size() + 1)); break;  // truncate
    }
  }
  return b;
}

// Runs `fn` on `n` mutants of `seed`; returns how many loaded without error.
int fuzz(const char* what, const std::vector<std::byte>& seed, int n, size_t focus_end,
         const std::function<void(std::vector<std::byte>&)>& fn) {
  std::mt19937_64 rng(0x5eed0000u + std::hash<std::string>()(what));
  int ok = 0;
  for (int i = 0; i < n; ++i) {
    auto m = mutate(seed, rng, focus_end);
    try {
      fn(m);
      ++ok;
    } catch (const Error&) {
    } catch (const std::exception& e) {
      ADD_FAILURE() << what << " mutant " << i << ": non-r3 exception " << typeid(e).name() << ": " << e.what();
      return ok;
    }
  }
  return ok;
}

std::vector<std::byte> bytes_of(const std::string& s) {
  std::vector<std::byte> b(s.size());
  std::memcpy(b.data(), s.data(), s.size());
  return b;
}

class Fuzz : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir = new std::string(test::scratch_dir("fuzz"));
    pth = new std::vector<std::byte>(test::read_bytes(test::write_tiny_pth(*dir, true, "dpt")));
  }
  static void TearDownTestSuite() {
    std::filesystem::remove_all(*dir);
    delete dir;
    delete pth;
  }
  static std::string* dir;
  static std::vector<std::byte>* pth;
};
std::string* Fuzz::dir = nullptr;
std::vector<std::byte>* Fuzz::pth = nullptr;

}  // namespace

TEST_F(Fuzz, Unpickler) {
  AddressSpaceLimit limit;
  auto zip = ZipArchive::parse("seed", nullptr, pth->data(), pth->size());
  const auto span = zip.stored_data(*zip.find("archive/data.pkl"));
  std::vector<std::byte> pkl(span.begin(), span.end());
  ASSERT_NO_THROW(pickle::unpickle(pkl, "seed"));
  const int ok = fuzz("pickle", pkl, iterations(3000), pkl.size(),
                      [](std::vector<std::byte>& b) { pickle::unpickle(b, "mutant"); });
  EXPECT_LT(ok, iterations(3000));  // mutations do reach the error paths
}

// The real data.pkl of a golden checkpoint (written by torch.save) as a second
// corpus: golden data, so skipped with a message outside CI and failed under CI=true.
TEST_F(Fuzz, GoldenPickle) {
  R3_REQUIRE_GOLDEN(golden, "regist3r_tiny/model.pth");
  AddressSpaceLimit limit;
  auto gz = ZipArchive::open(golden);
  auto gs = gz.stored_data(*gz.find(gz.entries().begin()->first.substr(0, gz.entries().begin()->first.find('/')) + "/data.pkl"));
  std::vector<std::byte> gp(gs.begin(), gs.end());
  ASSERT_NO_THROW(pickle::unpickle(gp, "golden"));
  const int n = std::max(1, iterations(3000) / 6);
  const int ok = fuzz("golden pickle", gp, n, gp.size(), [](std::vector<std::byte>& b) { pickle::unpickle(b, "mutant"); });
  if (n >= 100) {
    EXPECT_LT(ok, n);  // mutations do reach the error paths
  }
}

TEST_F(Fuzz, PthArchive) {
  AddressSpaceLimit limit;
  // Mutations go to the pickle at the start and to the directory at the end.
  auto run = [](std::vector<std::byte>& b) {
    auto owner = std::make_shared<std::vector<std::byte>>(std::move(b));
    auto zip = ZipArchive::parse("mutant", owner, owner->data(), owner->size());
    PthContents c = read_pth(zip);
    if (!c.constructor.empty())
      assemble_checkpoint(parse_constructor(c.constructor), c.constructor, std::move(c.weights), "mutant", "pth");
  };
  // A small archive (linear heads) keeps each round cheap.
  const auto seed = test::read_bytes(test::write_tiny_pth(*dir, false, "linear"));
  auto copy = seed;
  ASSERT_NO_THROW(run(copy));
  const int n = iterations(3000) / 3;
  fuzz("pth head", seed, n, 4096, run);
  fuzz("pth anywhere", seed, n, seed.size(), run);
}

TEST_F(Fuzz, Safetensors) {
  AddressSpaceLimit limit;
  const Checkpoint c = load_checkpoint(*dir + "/regist3r_dpt.pth");
  save_checkpoint_safetensors(c, *dir + "/f.safetensors", false);
  const auto st = test::read_bytes(*dir + "/f.safetensors");
  uint64_t header = 0;
  for (int i = 7; i >= 0; --i) header = header << 8 | uint64_t(st[size_t(i)]);
  auto run = [](std::vector<std::byte>& b) {
    auto f = SafetensorsFile::parse("mutant", nullptr, b.data(), b.size());
    auto ctor = f.metadata.find(kMetaConstructor);
    if (ctor != f.metadata.end())
      assemble_checkpoint(parse_constructor(ctor->second), ctor->second, WeightMap(f.tensors.begin(), f.tensors.end()),
                          "mutant", "safetensors");
  };
  auto copy = st;
  ASSERT_NO_THROW(run(copy));
  const int ok = fuzz("safetensors", st, iterations(3000), size_t(8 + header), run);
  EXPECT_LT(ok, iterations(3000));
}

TEST_F(Fuzz, ConfigParsers) {
  AddressSpaceLimit limit;
  const auto ctor = bytes_of(test::tiny_constructor(true, "dpt"));
  fuzz("constructor", ctor, iterations(3000), ctor.size(), [](std::vector<std::byte>& b) {
    const ModelConfig c = parse_constructor(std::string(reinterpret_cast<const char*>(b.data()), b.size()));
    describe_config(c);
  });
  const auto json = bytes_of(R"({"enc_depth": 4, "dec_depth": 10, "enc_embed_dim": 96, "pos_embed": "RoPE100",
    "img_size": [512, 512], "head_type": "dpt", "depth_mode": ["exp", -Infinity, Infinity], "conf_mode": ["exp", 1, Infinity]})");
  fuzz("hf config", json, iterations(3000), json.size(), [](std::vector<std::byte>& b) {
    ModelConfig c = parse_hf_config(std::string(reinterpret_cast<const char*>(b.data()), b.size()), "mutant");
    c.class_name = "AsymmetricCroCo3DStereo";
    describe_config(c);
  });
}
