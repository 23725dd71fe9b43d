// The numpy vocabulary of the restricted unpickler (model/checkpoint/numpy_pickle.h):
// arrays as numpy pickles them, and hostile or broken pickles refused with
// nothing run.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <unistd.h>

#include "model/checkpoint/numpy_pickle.h"
#include "model/checkpoint/pickle.h"
#include "tests/numpy_pickle_fixtures.h"

namespace r3 {
namespace {

using test::emit_ndarray;
using test::float_bytes;

pickle::Unpickled numpy_unpickle(const std::vector<std::byte>& b) {
  return pickle::unpickle(b, "test.pkl", pickle::Vocabulary::NumpyArrays);
}

std::string error_of(const std::vector<std::byte>& b) {
  try {
    auto u = numpy_unpickle(b);
    (void)ndarray_tensor(u, u.root, "test.pkl: array");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(NumpyPickle, ReadsAFloatArray) {
  PickleEmitter e;
  e.proto(4);
  const std::vector<float> v = {1, -2, 3.5f, 4, 5, 6};
  emit_ndarray(e, {2, 3}, "f4", float_bytes(v));
  e.stop();
  auto u = numpy_unpickle(e.bytes);
  const HostTensor t = ndarray_tensor(u, u.root, "x");
  EXPECT_EQ(t.dtype, DType::F32);
  EXPECT_EQ(t.shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(t.to_float(), v);
}

TEST(NumpyPickle, FortranOrderIsTransposedToCOrder) {
  PickleEmitter e;
  e.proto(4);
  // Fortran [2, 3]: column-major values of [[0, 1, 2], [3, 4, 5]].
  emit_ndarray(e, {2, 3}, "f4", float_bytes({0, 3, 1, 4, 2, 5}), /*fortran=*/true);
  e.stop();
  auto u = numpy_unpickle(e.bytes);
  EXPECT_EQ(ndarray_tensor(u, u.root, "x").to_float(), (std::vector<float>{0, 1, 2, 3, 4, 5}));
}

TEST(NumpyPickle, Float64AndIntegers) {
  PickleEmitter e;
  e.proto(4);
  std::string d(3 * 8, '\0');
  const double vals[3] = {0.25, -1e300, 7};
  std::memcpy(d.data(), vals, d.size());
  emit_ndarray(e, {3}, "f8", d);
  e.stop();
  auto u = numpy_unpickle(e.bytes);
  const HostTensor t = ndarray_tensor(u, u.root, "x");
  ASSERT_EQ(t.dtype, DType::F64);
  EXPECT_EQ(t.view<double>()[1], -1e300);
}

TEST(NumpyPickle, RefusesGlobalsOutsideTheAllowList) {
  for (auto [module, name] : std::vector<std::pair<std::string, std::string>>{
           {"os", "system"}, {"builtins", "eval"}, {"numpy", "load"}, {"numpy.core.multiarray", "frombuffer"},
           {"numpy.lib.npyio", "load"}, {"torch._utils", "_rebuild_tensor_v2"}, {"collections", "OrderedDict"},
           {"argparse", "Namespace"}, {"subprocess", "Popen"}}) {
    PickleEmitter e;
    e.proto(4).global(module, name).str("echo pwned").tuple1().reduce().stop();
    const std::string msg = error_of(e.bytes);
    EXPECT_NE(msg.find("refusing global '" + module + "." + name + "'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("test.pkl"), std::string::npos) << msg;
    EXPECT_FALSE(pickle::global_allowed(module, name, pickle::Vocabulary::NumpyArrays));
  }
  // The numpy names are not part of the checkpoint vocabulary either.
  EXPECT_FALSE(pickle::global_allowed("numpy.core.multiarray", "_reconstruct"));
  EXPECT_FALSE(pickle::global_allowed("numpy", "dtype"));
  EXPECT_TRUE(pickle::global_allowed("numpy", "dtype", pickle::Vocabulary::NumpyArrays));
}

TEST(NumpyPickle, ReconstructOnlyBuildsNdarrays) {
  PickleEmitter e;
  e.proto(4).global("numpy.core.multiarray", "_reconstruct").global("numpy", "dtype").integer(0).tuple1();
  test::emit_bytes(e, "b");
  e.tuple3().reduce().stop();
  EXPECT_NE(error_of(e.bytes).find("only numpy.ndarray"), std::string::npos) << error_of(e.bytes);
}

TEST(NumpyPickle, RefusesBrokenArrays) {
  auto array_error = [](const std::vector<int64_t>& shape, const std::string& type, const std::string& data,
                        const std::string& order = "<") {
    PickleEmitter e;
    e.proto(4);
    emit_ndarray(e, shape, type, data, false, order);
    e.stop();
    return error_of(e.bytes);
  };
  EXPECT_NE(array_error({2, 3}, "f4", float_bytes({1, 2, 3})).find("needs 24"), std::string::npos);
  EXPECT_NE(array_error({2}, "f4", float_bytes({1, 2}), ">").find("big-endian"), std::string::npos);
  EXPECT_NE(array_error({2}, "c16", std::string(32, '\0')).find("not supported"), std::string::npos);
  EXPECT_NE(array_error({-1}, "f4", "").find("shape"), std::string::npos);
}

TEST(NumpyPickle, EveryTruncationIsAnErrorNamingTheFile) {
  PickleEmitter e;
  e.proto(4).empty_dict().str("centroids");
  emit_ndarray(e, {2, 2}, "f4", float_bytes({1, 2, 3, 4}));
  e.setitem().stop();
  {
    auto whole = numpy_unpickle(e.bytes);
    ASSERT_EQ(ndarray_tensor(whole, whole.dict_get(whole.root, "centroids"), "x").to_float(),
              (std::vector<float>{1, 2, 3, 4}));
  }
  for (size_t n = 0; n < e.bytes.size(); ++n) {
    std::vector<std::byte> cut(e.bytes.begin(), e.bytes.begin() + std::ptrdiff_t(n));
    std::string msg;
    try {
      auto u = numpy_unpickle(cut);
      auto c = u.dict_get(u.root, "centroids");
      (void)ndarray_tensor(u, c, "test.pkl: centroids");
    } catch (const Error& err) {
      msg = err.what();
    }
    EXPECT_NE(msg.find("test.pkl"), std::string::npos) << "prefix " << n << ": " << msg;
  }
}

// Seeded mutations of a codebook pickle (the CI counterpart of fuzz_checkpoint's
// numpy case): every outcome is a result or an r3::Error.
TEST(NumpyPickle, MutatedCodebooksAreResultsOrErrors) {
  const auto seed = test::codebook_pickle(4, 4, 3, std::vector<float>(12, 0.5f));
  std::mt19937 rng(14);
  int errors = 0;
  for (int it = 0; it < 3000; ++it) {
    auto b = seed;
    const int flips = 1 + int(rng() % 4);
    for (int f = 0; f < flips; ++f) b[rng() % b.size()] = std::byte(rng() & 0xff);
    try {
      const auto u = numpy_unpickle(b);
      for (size_t r = 0; r < u.values.size(); ++r)
        if (u.values[r].kind == pickle::Kind::Object && u.values[r].text == "numpy.ndarray")
          (void)ndarray_tensor(u, pickle::Ref(r), "test.pkl");
    } catch (const Error&) {
      ++errors;
    }
  }
  EXPECT_GT(errors, 100);  // the mutations do reach the checks
}

TEST(NumpyPickle, ReadsAFile) {
  const auto dir = std::filesystem::temp_directory_path() / ("r3_numpy_pickle_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto bytes = test::codebook_pickle(3, 3, 2, {1, 2, 3, 4, 5, 6});
  const std::string path = (dir / "c.pkl").string();
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
  auto u = read_numpy_pickle(path);
  const auto t = ndarray_tensor(u, u.dict_get(u.dict_get(u.root, "state"), "centroids"), path);
  EXPECT_EQ(t.shape, (std::vector<int64_t>{3, 2}));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace r3
