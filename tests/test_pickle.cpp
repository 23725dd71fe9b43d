// The restricted unpickler: opcodes, memo, and the global whitelist.
#include <gtest/gtest.h>

#include <filesystem>

#include "model/checkpoint/pickle.h"
#include "model/checkpoint/pth_writer.h"

using namespace r3;
using namespace r3::pickle;

namespace {

Unpickled run(const PickleEmitter& p) { return unpickle(p.bytes, "test.pkl"); }

std::vector<std::byte> bytes_of(const std::string& s) {
  std::vector<std::byte> b(s.size());
  for (size_t i = 0; i < s.size(); ++i) b[i] = std::byte(uint8_t(s[i]));
  return b;
}

std::string error_of(const std::vector<std::byte>& b) {
  try {
    unpickle(b, "test.pkl");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Pickle, ScalarsContainersAndMemo) {
  PickleEmitter p;
  p.proto(2).empty_dict().put(0).mark();
  p.str("i").integer(-5).str("big").integer(int64_t(1) << 40).str("f").real(0.25).str("t").boolean(true);
  p.str("n").none().str("tup").integer(1).integer(2).tuple2().put(1).str("again").get(1);
  p.str("list").empty_list().mark().integer(3).integer(4).op('e');
  p.setitems().stop();
  const Unpickled u = run(p);
  auto get = [&](const char* k) { return u.at(u.dict_get(u.root, k)); };
  EXPECT_EQ(get("i").i, -5);
  EXPECT_EQ(get("big").i, int64_t(1) << 40);
  EXPECT_EQ(get("f").f, 0.25);
  EXPECT_EQ(get("t").kind, Kind::Bool);
  EXPECT_EQ(get("n").kind, Kind::None);
  EXPECT_EQ(get("tup").items.size(), 2u);
  EXPECT_EQ(u.dict_get(u.root, "tup"), u.dict_get(u.root, "again"));  // memo shares the object
  EXPECT_EQ(get("list").items.size(), 2u);
  EXPECT_EQ(u.at(get("list").items[1]).i, 4);
}

TEST(Pickle, Protocol4Framing) {
  // PROTO 4, FRAME, SHORT_BINUNICODE, MEMOIZE, STACK_GLOBAL, EMPTY_SET/ADDITEMS, LONG1.
  PickleEmitter p;
  p.proto(4).op(0x95).le(0, 8);
  p.op(0x8c).u8(11).raw("collections").op(0x94).op(0x8c).u8(11).raw("OrderedDict").op(0x94).op(0x93).op(0x94);
  p.empty_tuple().reduce().op(0x94);
  p.op(0x8c).u8(1).raw("s").op(0x8f).mark().integer(1).integer(2).op(0x90).setitem();
  p.op(0x8c).u8(1).raw("n").op(0x8a).u8(2).le(0xff00, 2).setitem();  // LONG1 two bytes: -256
  p.stop();
  const Unpickled u = run(p);
  EXPECT_EQ(u.at(u.root).kind, Kind::Dict);
  EXPECT_EQ(u.at(u.dict_get(u.root, "s")).items.size(), 2u);
  EXPECT_EQ(u.at(u.dict_get(u.root, "n")).i, -256);
}

TEST(Pickle, RefusesDangerousGlobals) {
  const std::string marker = (std::filesystem::temp_directory_path() / "r3_pickle_marker").string();
  std::filesystem::remove(marker);
  const std::pair<const char*, const char*> bad[] = {
      {"os", "system"}, {"posix", "system"}, {"builtins", "eval"}, {"builtins", "exec"}, {"builtins", "getattr"},
      {"subprocess", "Popen"}, {"__builtin__", "eval"}, {"torch", "load"}, {"collections", "namedtuple"},
      {"torch._utils", "_rebuild_device_tensor_from_numpy"}};
  for (auto [module, name] : bad) {
    const std::string full = std::string(module) + "." + name;
    SCOPED_TRACE(full);
    // GLOBAL + REDUCE (protocol 2).
    PickleEmitter p;
    p.proto(2).global(module, name).str("touch " + marker).tuple1().reduce().stop();
    std::string msg = error_of(p.bytes);
    EXPECT_NE(msg.find("refusing global '" + full + "'"), std::string::npos) << msg;
    // STACK_GLOBAL (protocol 4).
    PickleEmitter q;
    q.proto(4).op(0x8c).u8(uint8_t(std::strlen(module))).raw(module).op(0x8c).u8(uint8_t(std::strlen(name))).raw(name);
    q.op(0x93).str("touch " + marker).tuple1().reduce().stop();
    msg = error_of(q.bytes);
    EXPECT_NE(msg.find("refusing global '" + full + "'"), std::string::npos) << msg;
    // INST (protocol 0).
    msg = error_of(bytes_of(std::string("(S'touch x'\ni") + module + "\n" + name + "\n."));
    EXPECT_NE(msg.find("refusing global '" + full + "'"), std::string::npos) << msg;
  }
  EXPECT_FALSE(std::filesystem::exists(marker)) << "nothing may ever be executed";
  EXPECT_FALSE(global_allowed("os", "system"));
  EXPECT_TRUE(global_allowed("torch", "BFloat16Storage"));
  EXPECT_TRUE(global_allowed("torch", "UntypedStorage"));
  EXPECT_TRUE(global_allowed("argparse", "Namespace"));
}

TEST(Pickle, WhitelistedGlobalsCannotBeMisused) {
  // A storage class is not callable; a dict cannot be reduced; EXT opcodes are refused.
  PickleEmitter a;
  a.proto(2).global("torch", "FloatStorage").integer(4).tuple1().reduce().stop();
  EXPECT_NE(error_of(a.bytes).find("cannot be called"), std::string::npos);
  PickleEmitter b;
  b.proto(2).empty_dict().empty_tuple().reduce().stop();
  EXPECT_NE(error_of(b.bytes).find("non-callable"), std::string::npos);
  PickleEmitter c;
  c.proto(2).op(0x82).u8(1).stop();
  EXPECT_NE(error_of(c.bytes).find("EXT"), std::string::npos);
  // A persistent id that is not a storage tuple.
  PickleEmitter d;
  d.proto(2).str("x").binpersid().stop();
  EXPECT_NE(error_of(d.bytes).find("persistent id"), std::string::npos);
}

TEST(Pickle, NamespaceAndTensor) {
  PickleEmitter p;
  p.proto(2).empty_dict().mark();
  p.str("args").global("argparse", "Namespace").empty_tuple().newobj().empty_dict().str("model").str("X(a=1)").setitem().build();
  p.str("t").global("torch._utils", "_rebuild_tensor_v2").mark();
  p.mark().str("storage").global("torch", "HalfStorage").str("7").str("cpu").integer(12).tuple().binpersid();
  p.integer(2).integer(2).integer(5).tuple2().integer(5).integer(1).tuple2().boolean(false);
  p.global("collections", "OrderedDict").empty_tuple().reduce().tuple().reduce();
  p.setitems().stop();
  const Unpickled u = run(p);
  const Ref args = u.dict_get(u.root, "args");
  EXPECT_EQ(u.at(args).text, "argparse.Namespace");
  EXPECT_EQ(u.at(u.attr_get(args, "model")).text, "X(a=1)");
  const Value& t = u.at(u.dict_get(u.root, "t"));
  ASSERT_EQ(t.kind, Kind::Tensor);
  EXPECT_EQ(t.dtype, DType::F16);
  EXPECT_EQ(t.storage_offset, 2);
  EXPECT_EQ(t.shape, (std::vector<int64_t>{2, 5}));
  EXPECT_EQ(t.stride, (std::vector<int64_t>{5, 1}));
  EXPECT_EQ(u.at(t.storage).text, "7");
  EXPECT_EQ(u.at(t.storage).numel, 12);
}

TEST(Pickle, MalformedInputIsAnErrorNotACrash) {
  // Every prefix of a valid pickle fails cleanly.
  PickleEmitter p;
  p.proto(2).empty_dict().put(0).mark().str("a").integer(70000).str("b").real(1.5).str("c").global("collections", "OrderedDict");
  p.empty_tuple().reduce().setitems().stop();
  ASSERT_NO_THROW(run(p));
  for (size_t n = 0; n < p.bytes.size(); ++n) {
    std::vector<std::byte> cut(p.bytes.begin(), p.bytes.begin() + std::ptrdiff_t(n));
    EXPECT_THROW(unpickle(cut, "cut"), Error) << n;
  }
  // Declared lengths far beyond the data never allocate them.
  EXPECT_NE(error_of(bytes_of(std::string("\x80\x02X\xff\xff\xff\x7f", 8))).find("truncated"), std::string::npos);
  EXPECT_NE(error_of(bytes_of(std::string("\x80\x04\x8d\xff\xff\xff\xff\xff\xff\xff\xff", 11))).find("truncated"), std::string::npos);
  EXPECT_NE(error_of(bytes_of(std::string("\x80\x02\x8b\xff\xff\xff\x7f", 7))).find("out of range"), std::string::npos);
  // Stack and memo misuse.
  EXPECT_NE(error_of(bytes_of("\x80\x02.")).find("underflow"), std::string::npos);
  EXPECT_NE(error_of(bytes_of("\x80\x02h\x05.")).find("memo"), std::string::npos);
  EXPECT_NE(error_of(bytes_of("\x80\x02t.")).find("MARK"), std::string::npos);
  EXPECT_NE(error_of(bytes_of("\x80\x09N.")).find("protocol"), std::string::npos);
  EXPECT_NE(error_of(bytes_of("\x80\x02\xff.")).find("unknown opcode"), std::string::npos);
}

TEST(Pickle, CyclesAndDeepNestingAreHarmless) {
  // l = []; l.append(l) -- legal pickle; the arena holds it without recursion.
  PickleEmitter p;
  p.proto(2).empty_list().put(0).get(0).op('a').stop();
  const Unpickled u = run(p);
  EXPECT_EQ(u.at(u.root).items[0], u.root);
  // 200000 nested lists.
  PickleEmitter q;
  q.proto(2);
  for (int i = 0; i < 200000; ++i) q.empty_list();
  for (int i = 0; i < 199999; ++i) q.op('a');
  q.stop();
  EXPECT_NO_THROW(run(q));
}
