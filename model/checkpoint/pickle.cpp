#include "model/checkpoint/pickle.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <unordered_map>

#include "core/error.h"

namespace r3::pickle {
namespace {

constexpr int kMaxDims = 16;

struct StorageClass {
  const char* name;
  DType dtype;
};
constexpr StorageClass kStorageClasses[] = {
    {"FloatStorage", DType::F32}, {"HalfStorage", DType::F16},  {"BFloat16Storage", DType::BF16},
    {"DoubleStorage", DType::F64}, {"LongStorage", DType::I64}, {"IntStorage", DType::I32},
    {"ShortStorage", DType::I16},  {"CharStorage", DType::I8},  {"ByteStorage", DType::U8},
    {"BoolStorage", DType::Bool},  {"UntypedStorage", DType::U8}};

const StorageClass* storage_class(std::string_view module, std::string_view name) {
  if (module != "torch") return nullptr;
  for (auto& c : kStorageClasses)
    if (name == c.name) return &c;
  return nullptr;
}

// Appends the UTF-8 encoding of code point `cp`.
void append_utf8(std::string& s, uint32_t cp) {
  if (cp < 0x80) {
    s.push_back(char(cp));
  } else if (cp < 0x800) {
    s.push_back(char(0xc0 | cp >> 6));
    s.push_back(char(0x80 | (cp & 0x3f)));
  } else if (cp < 0x10000) {
    s.push_back(char(0xe0 | cp >> 12));
    s.push_back(char(0x80 | (cp >> 6 & 0x3f)));
    s.push_back(char(0x80 | (cp & 0x3f)));
  } else {
    s.push_back(char(0xf0 | cp >> 18));
    s.push_back(char(0x80 | (cp >> 12 & 0x3f)));
    s.push_back(char(0x80 | (cp >> 6 & 0x3f)));
    s.push_back(char(0x80 | (cp & 0x3f)));
  }
}

class Machine {
 public:
  Machine(std::span<const std::byte> data, const std::string& name, Vocabulary vocabulary)
      : d_(data), name_(name), vocabulary_(vocabulary) {}

  Unpickled run() {
    out_.values.reserve(std::min<size_t>(d_.size() / 4 + 16, size_t(1) << 22));  // about one value per 4-8 bytes
    stack_.reserve(64);
    while (true) {
      const size_t at = pos_;
      const uint8_t op = u8();
      op_pos_ = at;
      if (step(op)) break;
    }
    if (!marks_.empty()) fail("MARK left open at STOP");
    return std::move(out_);
  }

 private:
  std::span<const std::byte> d_;
  const std::string& name_;
  Vocabulary vocabulary_;
  size_t pos_ = 0, op_pos_ = 0;
  Unpickled out_;
  std::vector<Ref> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<uint64_t, Ref> memo_;

  [[noreturn]] void fail(const std::string& why) const {
    throw Error(name_ + ": pickle error at byte " + std::to_string(op_pos_) + ": " + why);
  }

  // ---- input
  void need(uint64_t n) const {
    if (n > d_.size() - pos_) fail("truncated (needs " + std::to_string(n) + " more bytes)");
  }
  uint8_t u8() {
    need(1);
    return uint8_t(d_[pos_++]);
  }
  uint64_t le(int n) {
    need(uint64_t(n));
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i) v = v << 8 | uint64_t(d_[pos_ + size_t(i)]);
    pos_ += size_t(n);
    return v;
  }
  std::string bytes(uint64_t n) {
    need(n);
    std::string s(reinterpret_cast<const char*>(d_.data() + pos_), size_t(n));
    pos_ += size_t(n);
    return s;
  }
  std::string line() {
    const void* nl = std::memchr(d_.data() + pos_, '\n', d_.size() - pos_);
    if (!nl) fail("truncated (line without a newline)");
    size_t n = size_t(static_cast<const std::byte*>(nl) - (d_.data() + pos_));
    std::string s = bytes(n);
    ++pos_;
    return s;
  }

  // ---- values
  Ref make(Value v) {
    out_.values.push_back(std::move(v));
    return Ref(out_.values.size() - 1);
  }
  Ref make_kind(Kind k) {
    Value v;
    v.kind = k;
    return make(std::move(v));
  }
  Ref make_int(int64_t i, Kind k = Kind::Int) {
    Value v;
    v.kind = k;
    v.i = i;
    return make(std::move(v));
  }
  Ref make_text(Kind k, std::string s) {
    Value v;
    v.kind = k;
    v.text = std::move(s);
    return make(std::move(v));
  }
  Value& val(Ref r) { return out_.values[size_t(r)]; }

  void push(Ref r) { stack_.push_back(r); }
  Ref pop() {
    if (stack_.size() <= (marks_.empty() ? 0 : marks_.back())) fail("stack underflow");
    Ref r = stack_.back();
    stack_.pop_back();
    return r;
  }
  Ref top() {
    if (stack_.size() <= (marks_.empty() ? 0 : marks_.back())) fail("stack underflow");
    return stack_.back();
  }
  std::vector<Ref> pop_mark() {
    if (marks_.empty()) fail("no MARK on the stack");
    size_t m = marks_.back();
    marks_.pop_back();
    std::vector<Ref> items(stack_.begin() + std::ptrdiff_t(m), stack_.end());
    stack_.resize(m);
    return items;
  }
  Ref tuple(std::vector<Ref> items) {
    Value v;
    v.kind = Kind::Tuple;
    v.items = std::move(items);
    return make(std::move(v));
  }

  Value& expect(Ref r, Kind k, const char* what) {
    Value& v = val(r);
    if (v.kind != k) fail(std::string(what) + " must be a " + kind_name(k) + ", not " + out_.describe(r));
    return v;
  }
  int64_t expect_int(Ref r, const char* what) {
    const Value& v = val(r);
    if (v.kind != Kind::Int && v.kind != Kind::Bool) fail(std::string(what) + " must be an int, not " + out_.describe(r));
    return v.i;
  }

  // ---- globals: only names on the whitelist ever become values
  Ref global(const std::string& module, const std::string& name) {
    if (!global_allowed(module, name, vocabulary_)) {
      if (vocabulary_ == Vocabulary::NumpyArrays)
        fail("refusing global '" + module + "." + name + "': only numpy arrays (numpy.core.multiarray._reconstruct, "
             "numpy.ndarray, numpy.dtype, numpy.core.multiarray.scalar) may appear in this pickle; nothing is executed");
      fail("refusing global '" + module + "." + name + "': only state-dict types (OrderedDict, torch tensors and "
           "storages, argparse.Namespace) may appear in a checkpoint; nothing is executed");
    }
    return make_text(Kind::Global, module + "." + name);
  }

  // The interpretation of every callable on the whitelist.
  Ref call(Ref callable, const std::vector<Ref>& args, const char* how) {
    const Value& c = val(callable);
    if (c.kind != Kind::Global) fail(std::string(how) + " of a non-callable " + out_.describe(callable));
    const std::string fn = c.text;
    if (fn == "collections.OrderedDict" || fn == "builtins.dict") {
      Ref d = make_kind(Kind::Dict);
      if (args.size() == 1) {  // OrderedDict([(k, v), ...])
        const Value& src = val(args[0]);
        if (src.kind != Kind::List && src.kind != Kind::Tuple) fail(fn + " argument must be a list of pairs");
        std::vector<Ref> kv;
        for (Ref p : src.items) {
          const Value& pair = val(p);
          if ((pair.kind != Kind::Tuple && pair.kind != Kind::List) || pair.items.size() != 2)
            fail(fn + " argument must be a list of pairs");
          kv.push_back(pair.items[0]);
          kv.push_back(pair.items[1]);
        }
        val(d).items = std::move(kv);
      } else if (!args.empty()) {
        fail(fn + " takes at most one argument");
      }
      return d;
    }
    if (fn == "argparse.Namespace") {
      if (!args.empty()) fail("argparse.Namespace takes no positional arguments");
      return make_text(Kind::Object, fn);
    }
    if (fn == "builtins.set" || fn == "builtins.frozenset") {
      Ref s = make_kind(Kind::Set);
      if (args.size() == 1) {
        const Value& src = val(args[0]);
        if (src.kind != Kind::List && src.kind != Kind::Tuple && src.kind != Kind::Set)
          fail(fn + " argument must be a list");
        std::vector<Ref> items = src.items;
        val(s).items = std::move(items);
      } else if (!args.empty()) {
        fail(fn + " takes at most one argument");
      }
      return s;
    }
    if (fn == "builtins.bytearray") {
      if (args.empty()) return make_text(Kind::Bytes, "");
      const Value& src = val(args[0]);
      if (src.kind != Kind::Bytes) fail("bytearray argument must be bytes");
      return make_text(Kind::Bytes, src.text);
    }
    if (fn == "torch._utils._rebuild_tensor_v2") {
      // (storage, storage_offset, size, stride, requires_grad, backward_hooks[, metadata])
      if (args.size() < 4 || args.size() > 7) fail("_rebuild_tensor_v2 needs 6 or 7 arguments");
      expect(args[0], Kind::Storage, "_rebuild_tensor_v2 storage");
      Value t;
      t.kind = Kind::Tensor;
      t.storage = args[0];
      t.storage_offset = expect_int(args[1], "storage offset");
      const Value& size = expect(args[2], Kind::Tuple, "tensor size");
      const Value& stride = expect(args[3], Kind::Tuple, "tensor stride");
      if (size.items.size() != stride.items.size())
        fail("tensor size and stride have different lengths");
      if (size.items.size() > size_t(kMaxDims)) fail("tensor has more than 16 dimensions");
      if (t.storage_offset < 0) fail("negative storage offset");
      for (size_t k = 0; k < size.items.size(); ++k) {
        int64_t n = expect_int(size.items[k], "tensor size"), s = expect_int(stride.items[k], "tensor stride");
        if (n < 0 || s < 0) fail("negative tensor size or stride");
        t.shape.push_back(n);
        t.stride.push_back(s);
      }
      t.dtype = val(args[0]).dtype;
      return make(std::move(t));
    }
    if (fn == "torch._utils._rebuild_parameter") {  // (data, requires_grad, backward_hooks)
      if (args.size() != 3) fail("_rebuild_parameter needs 3 arguments");
      expect(args[0], Kind::Tensor, "_rebuild_parameter data");
      return args[0];
    }
    if (fn == "numpy.core.multiarray._reconstruct" || fn == "numpy._core.multiarray._reconstruct") {
      // _reconstruct(numpy.ndarray, (0,), b'b'): an empty array that BUILD fills.
      if (args.size() != 3) fail("_reconstruct needs 3 arguments");
      const Value& cls = val(args[0]);
      if (cls.kind != Kind::Global || cls.text != "numpy.ndarray")
        fail("_reconstruct of " + out_.describe(args[0]) + " (only numpy.ndarray is accepted)");
      return make_text(Kind::Object, "numpy.ndarray");
    }
    if (fn == "numpy.dtype") {  // dtype('f4', False, True), byte order set by BUILD
      if (args.empty() || args.size() > 3) fail("numpy.dtype needs 1 to 3 arguments");
      Ref d = make_text(Kind::Object, "numpy.dtype");
      val(d).text2 = expect(args[0], Kind::String, "numpy.dtype type string").text;
      return d;
    }
    if (fn == "numpy.core.multiarray.scalar" || fn == "numpy._core.multiarray.scalar") {
      return numpy_scalar(args);
    }
    fail("'" + fn + "' cannot be called here (it only names a type)");
  }

  // numpy.core.multiarray.scalar(dtype, raw bytes): an int or float value.
  Ref numpy_scalar(const std::vector<Ref>& args) {
    if (args.size() != 2) fail("numpy scalar needs 2 arguments");
    const Value& dt = val(args[0]);
    if (dt.kind != Kind::Object || dt.text != "numpy.dtype") fail("numpy scalar of " + out_.describe(args[0]));
    const Value& raw = val(args[1]);
    if (raw.kind != Kind::Bytes && raw.kind != Kind::String) fail("numpy scalar data must be bytes");
    const std::string& t = dt.text2;
    const std::string& b = raw.text;
    auto read = [&](auto sample) {
      using T = decltype(sample);
      if (b.size() != sizeof(T)) fail("numpy scalar of type '" + t + "' has " + std::to_string(b.size()) + " bytes");
      T v;
      std::memcpy(&v, b.data(), sizeof(T));
      return v;
    };
    Value v;
    if (t == "f8") { v.kind = Kind::Float; v.f = read(double()); }
    else if (t == "f4") { v.kind = Kind::Float; v.f = read(float()); }
    else if (t == "i8") { v.kind = Kind::Int; v.i = read(int64_t()); }
    else if (t == "i4") { v.kind = Kind::Int; v.i = read(int32_t()); }
    else if (t == "u4") { v.kind = Kind::Int; v.i = read(uint32_t()); }
    else if (t == "b1") { v.kind = Kind::Bool; v.i = read(uint8_t()) != 0; }
    else fail("numpy scalar of type '" + t + "' is not supported");
    return make(std::move(v));
  }

  // BUILD: instance state, set as attributes (Namespace fields, OrderedDict._metadata).
  void build(Ref obj, Ref state) {
    Value& o = val(obj);
    if (o.kind == Kind::Object && (o.text == "numpy.ndarray" || o.text == "numpy.dtype")) {
      if (o.state >= 0) fail("BUILD applied twice to a " + o.text);
      if (val(state).kind != Kind::Tuple) fail(o.text + " state must be a tuple, not " + out_.describe(state));
      o.state = state;
      return;
    }
    if (o.kind != Kind::Object && o.kind != Kind::Dict) fail("BUILD on " + out_.describe(obj));
    auto add = [&](Ref dict) {
      if (val(dict).kind == Kind::None) return;
      const Value& s = expect(dict, Kind::Dict, "BUILD state");
      std::vector<Ref> kv = s.items;
      for (size_t k = 0; k < kv.size(); k += 2) expect(kv[k], Kind::String, "attribute name");
      auto& attrs = val(obj).attrs;
      attrs.insert(attrs.end(), kv.begin(), kv.end());
    };
    const Value& s = val(state);
    if (s.kind == Kind::Tuple && s.items.size() == 2) {  // (dict state, slot state)
      Ref a = s.items[0], b = s.items[1];
      add(a);
      add(b);
    } else {
      add(state);
    }
  }

  Ref persistent(Ref pid) {
    const Value& t = val(pid);
    // ('storage', storage_class, key, location, numel)
    if (t.kind != Kind::Tuple || t.items.size() != 5 || val(t.items[0]).kind != Kind::String ||
        val(t.items[0]).text != "storage")
      fail("persistent id is not a torch storage reference ('storage', type, key, location, numel): " +
           out_.describe(pid));
    const Value& cls = val(t.items[1]);
    const StorageClass* sc = nullptr;
    if (cls.kind == Kind::Global) {
      auto dot = cls.text.rfind('.');
      sc = storage_class(std::string_view(cls.text).substr(0, dot), std::string_view(cls.text).substr(dot + 1));
    }
    if (!sc) fail("persistent id names " + out_.describe(t.items[1]) + " instead of a torch storage class");
    Value s;
    s.kind = Kind::Storage;
    s.dtype = sc->dtype;
    s.text = expect(t.items[2], Kind::String, "storage key").text;
    s.location = expect(t.items[3], Kind::String, "storage location").text;
    s.numel = expect_int(t.items[4], "storage size");
    if (s.numel < 0) fail("negative storage size");
    return make(std::move(s));
  }

  void setitems(Ref dict, const std::vector<Ref>& kv) {
    if (kv.size() % 2) fail("SETITEMS with an odd number of items");
    Value& d = expect(dict, Kind::Dict, "SETITEM target");
    d.items.insert(d.items.end(), kv.begin(), kv.end());
  }
  void appends(Ref list, const std::vector<Ref>& items) {
    Value& l = val(list);
    if (l.kind != Kind::List && l.kind != Kind::Set) fail("APPEND to " + out_.describe(list));
    l.items.insert(l.items.end(), items.begin(), items.end());
  }

  Ref memo_get(uint64_t k) {
    auto it = memo_.find(k);
    if (it == memo_.end()) fail("memo key " + std::to_string(k) + " was never stored");
    return it->second;
  }
  void memo_put(uint64_t k) { memo_[k] = top(); }

  int64_t text_int(const std::string& s) {
    if (s.empty()) fail("empty integer");
    errno = 0;
    char* end = nullptr;
    long long v = std::strtoll(s.c_str(), &end, 10);
    if (errno || (*end && !(end[0] == 'L' && end[1] == 0))) fail("bad or out-of-range integer '" + s + "'");
    return v;
  }
  int64_t binary_long(uint64_t n) {
    if (n > 8) fail("integer of " + std::to_string(n) + " bytes is out of range");
    if (n == 0) return 0;
    uint64_t v = le(int(n));
    if (n < 8 && (v >> (8 * n - 1)) & 1) v |= ~uint64_t(0) << (8 * n);  // sign-extend
    return int64_t(v);
  }
  std::string quoted(const std::string& s) {  // protocol 0 STRING: a Python repr
    if (s.size() < 2 || (s[0] != '\'' && s[0] != '"') || s.back() != s[0]) fail("malformed STRING");
    std::string out;
    for (size_t k = 1; k + 1 < s.size(); ++k) {
      char c = s[k];
      if (c != '\\') { out.push_back(c); continue; }
      if (++k + 1 >= s.size()) fail("malformed escape in STRING");
      switch (s[k]) {
        case 'n': out.push_back('\n'); break;
        case 't': out.push_back('\t'); break;
        case 'r': out.push_back('\r'); break;
        case '\\': case '\'': case '"': out.push_back(s[k]); break;
        case 'x': {
          if (k + 3 >= s.size()) fail("malformed \\x escape in STRING");
          out.push_back(char(std::strtol(s.substr(k + 1, 2).c_str(), nullptr, 16)));
          k += 2;
          break;
        }
        default: fail("unsupported escape in STRING");
      }
    }
    return out;
  }
  std::string raw_unicode(const std::string& s) {  // protocol 0 UNICODE: raw-unicode-escape
    std::string out;
    for (size_t k = 0; k < s.size(); ++k) {
      if (s[k] == '\\' && k + 1 < s.size() && (s[k + 1] == 'u' || s[k + 1] == 'U')) {
        size_t n = s[k + 1] == 'u' ? 4 : 8;
        if (k + 2 + n > s.size()) fail("malformed \\u escape in UNICODE");
        uint32_t cp = uint32_t(std::strtoul(s.substr(k + 2, n).c_str(), nullptr, 16));
        if (cp > 0x10ffff) fail("code point out of range in UNICODE");
        append_utf8(out, cp);
        k += 1 + n;
      } else {
        append_utf8(out, uint8_t(s[k]));
      }
    }
    return out;
  }

  // Returns true at STOP.
  bool step(uint8_t op) {
    switch (op) {
      case 0x80: {  // PROTO
        uint8_t v = u8();
        if (v > 5) fail("pickle protocol " + std::to_string(v) + " is newer than 5");
        return false;
      }
      case 0x95: {  // FRAME: a length hint only
        uint64_t n = le(8);
        if (n > d_.size() - pos_) fail("FRAME longer than the data");
        return false;
      }
      case '.': {  // STOP
        out_.root = pop();
        return true;
      }
      case '(': marks_.push_back(stack_.size()); return false;
      case '0': pop(); return false;
      case '1': pop_mark(); return false;
      case '2': push(top()); return false;
      // ---- scalars
      case 'N': push(make_kind(Kind::None)); return false;
      case 0x88: push(make_int(1, Kind::Bool)); return false;
      case 0x89: push(make_int(0, Kind::Bool)); return false;
      case 'K': push(make_int(int64_t(le(1)))); return false;
      case 'M': push(make_int(int64_t(le(2)))); return false;
      case 'J': push(make_int(int64_t(int32_t(uint32_t(le(4)))))); return false;
      case 0x8a: { uint64_t n = le(1); push(make_int(binary_long(n))); return false; }
      case 0x8b: {
        uint64_t n = le(4);
        push(make_int(binary_long(n)));
        return false;
      }
      case 'I': {
        std::string s = line();
        if (s == "00") push(make_int(0, Kind::Bool));
        else if (s == "01") push(make_int(1, Kind::Bool));
        else push(make_int(text_int(s)));
        return false;
      }
      case 'L': push(make_int(text_int(line()))); return false;
      case 'F': {
        std::string s = line();
        char* end = nullptr;
        double v = std::strtod(s.c_str(), &end);
        if (s.empty() || *end) fail("bad FLOAT '" + s + "'");
        Value f;
        f.kind = Kind::Float;
        f.f = v;
        push(make(std::move(f)));
        return false;
      }
      case 'G': {
        uint64_t bits = 0;
        need(8);
        for (int k = 0; k < 8; ++k) bits = bits << 8 | uint64_t(d_[pos_ + size_t(k)]);  // big-endian
        pos_ += 8;
        Value f;
        f.kind = Kind::Float;
        std::memcpy(&f.f, &bits, 8);
        push(make(std::move(f)));
        return false;
      }
      // ---- strings and bytes
      case 'X': { uint64_t n = le(4); push(make_text(Kind::String, bytes(n))); return false; }
      case 0x8c: { uint64_t n = le(1); push(make_text(Kind::String, bytes(n))); return false; }
      case 0x8d: { uint64_t n = le(8); push(make_text(Kind::String, bytes(n))); return false; }
      case 'V': push(make_text(Kind::String, raw_unicode(line()))); return false;
      case 'S': push(make_text(Kind::String, quoted(line()))); return false;
      case 'T': {
        int64_t n = int32_t(uint32_t(le(4)));
        if (n < 0) fail("negative BINSTRING length");
        push(make_text(Kind::String, bytes(uint64_t(n))));
        return false;
      }
      case 'U': { uint64_t n = le(1); push(make_text(Kind::String, bytes(n))); return false; }
      case 'B': { uint64_t n = le(4); push(make_text(Kind::Bytes, bytes(n))); return false; }
      case 'C': { uint64_t n = le(1); push(make_text(Kind::Bytes, bytes(n))); return false; }
      case 0x8e: case 0x96: { uint64_t n = le(8); push(make_text(Kind::Bytes, bytes(n))); return false; }
      case 0x97: fail("out-of-band buffers (NEXT_BUFFER) are not supported");
      case 0x98: top(); return false;  // READONLY_BUFFER
      // ---- containers
      case ')': push(tuple({})); return false;
      case 't': push(tuple(pop_mark())); return false;
      case 0x85: { Ref a = pop(); push(tuple({a})); return false; }
      case 0x86: { Ref b = pop(), a = pop(); push(tuple({a, b})); return false; }
      case 0x87: { Ref c = pop(), b = pop(), a = pop(); push(tuple({a, b, c})); return false; }
      case ']': push(make_kind(Kind::List)); return false;
      case 'l': { auto items = pop_mark(); Ref l = make_kind(Kind::List); val(l).items = std::move(items); push(l); return false; }
      case '}': push(make_kind(Kind::Dict)); return false;
      case 'd': {
        auto kv = pop_mark();
        Ref d = make_kind(Kind::Dict);
        setitems(d, kv);
        push(d);
        return false;
      }
      case 0x8f: push(make_kind(Kind::Set)); return false;
      case 0x91: { auto items = pop_mark(); Ref s = make_kind(Kind::Set); val(s).items = std::move(items); push(s); return false; }
      case 'a': { Ref v = pop(); appends(top(), {v}); return false; }
      case 'e': { auto items = pop_mark(); appends(top(), items); return false; }
      case 0x90: {  // ADDITEMS
        auto items = pop_mark();
        Ref s = top();
        if (val(s).kind != Kind::Set) fail("ADDITEMS to " + out_.describe(s));
        appends(s, items);
        return false;
      }
      case 's': { Ref v = pop(), k = pop(); setitems(top(), {k, v}); return false; }
      case 'u': { auto kv = pop_mark(); setitems(top(), kv); return false; }
      // ---- memo
      case 'g': { std::string s = line(); int64_t k = text_int(s); if (k < 0) fail("negative memo key"); push(memo_get(uint64_t(k))); return false; }
      case 'h': push(memo_get(le(1))); return false;
      case 'j': push(memo_get(le(4))); return false;
      case 'p': { std::string s = line(); int64_t k = text_int(s); if (k < 0) fail("negative memo key"); memo_put(uint64_t(k)); return false; }
      case 'q': memo_put(le(1)); return false;
      case 'r': memo_put(le(4)); return false;
      case 0x94: memo_put(memo_.size()); return false;
      // ---- globals and objects
      case 'c': {
        std::string module = line();
        std::string name = line();
        push(global(module, name));
        return false;
      }
      case 0x93: {  // STACK_GLOBAL
        Ref n = pop(), m = pop();
        const Value& mv = val(m);
        const Value& nv = val(n);
        if (mv.kind != Kind::String || nv.kind != Kind::String) fail("STACK_GLOBAL needs two strings");
        std::string module = mv.text, name = nv.text;
        push(global(module, name));
        return false;
      }
      case 0x82: case 0x83: case 0x84: fail("extension-registry globals (EXT1/2/4) are refused");
      case 'R': {  // REDUCE
        Ref args = pop(), fn = pop();
        std::vector<Ref> a = expect(args, Kind::Tuple, "REDUCE arguments").items;
        push(call(fn, a, "REDUCE"));
        return false;
      }
      case 0x81: {  // NEWOBJ cls.__new__(cls, *args)
        Ref args = pop(), cls = pop();
        std::vector<Ref> a = expect(args, Kind::Tuple, "NEWOBJ arguments").items;
        push(call(cls, a, "NEWOBJ"));
        return false;
      }
      case 0x92: {  // NEWOBJ_EX
        Ref kwargs = pop(), args = pop(), cls = pop();
        std::vector<Ref> a = expect(args, Kind::Tuple, "NEWOBJ_EX arguments").items;
        if (!expect(kwargs, Kind::Dict, "NEWOBJ_EX keyword arguments").items.empty())
          fail("NEWOBJ_EX with keyword arguments is not supported");
        push(call(cls, a, "NEWOBJ_EX"));
        return false;
      }
      case 'i': {  // INST module\nname\n, arguments since MARK
        std::string module = line();
        std::string name = line();
        Ref cls = global(module, name);
        auto a = pop_mark();
        push(call(cls, a, "INST"));
        return false;
      }
      case 'o': {  // OBJ: MARK cls args...
        auto items = pop_mark();
        if (items.empty()) fail("OBJ without a class");
        std::vector<Ref> a(items.begin() + 1, items.end());
        push(call(items[0], a, "OBJ"));
        return false;
      }
      case 'b': { Ref state = pop(); build(top(), state); return false; }
      case 'Q': { Ref pid = pop(); push(persistent(pid)); return false; }
      case 'P': fail("text persistent ids (PERSID) are not torch storages");
      default: {
        char hex[8];
        std::snprintf(hex, sizeof hex, "0x%02x", op);
        fail(std::string("unknown opcode ") + hex);
      }
    }
  }
};

}  // namespace

const char* kind_name(Kind k) {
  switch (k) {
    case Kind::None: return "None";
    case Kind::Bool: return "bool";
    case Kind::Int: return "int";
    case Kind::Float: return "float";
    case Kind::String: return "str";
    case Kind::Bytes: return "bytes";
    case Kind::Tuple: return "tuple";
    case Kind::List: return "list";
    case Kind::Dict: return "dict";
    case Kind::Set: return "set";
    case Kind::Global: return "global";
    case Kind::Object: return "object";
    case Kind::Storage: return "storage";
    case Kind::Tensor: return "tensor";
  }
  return "?";
}

bool global_allowed(std::string_view module, std::string_view name, Vocabulary vocabulary) {
  if (vocabulary == Vocabulary::NumpyArrays) {
    if (module == "numpy.core.multiarray" || module == "numpy._core.multiarray")
      return name == "_reconstruct" || name == "scalar";
    if (module == "numpy") return name == "ndarray" || name == "dtype";
    return false;
  }
  if (storage_class(module, name)) return true;
  if (module == "collections") return name == "OrderedDict";
  if (module == "torch._utils") return name == "_rebuild_tensor_v2" || name == "_rebuild_parameter";
  if (module == "argparse") return name == "Namespace";
  if (module == "builtins" || module == "__builtin__")
    return name == "set" || name == "frozenset" || name == "dict" || name == "bytearray";
  return false;
}

Ref Unpickled::dict_get(Ref dict, std::string_view key) const {
  const Value& d = at(dict);
  if (d.kind != Kind::Dict) return -1;
  Ref found = -1;
  for (size_t k = 0; k + 1 < d.items.size(); k += 2) {
    const Value& kv = at(d.items[k]);
    if (kv.kind == Kind::String && kv.text == key) found = d.items[k + 1];
  }
  return found;
}

Ref Unpickled::attr_get(Ref obj, std::string_view name) const {
  const Value& o = at(obj);
  Ref found = -1;
  for (size_t k = 0; k + 1 < o.attrs.size(); k += 2)
    if (at(o.attrs[k]).text == name) found = o.attrs[k + 1];
  return found;
}

std::string Unpickled::describe(Ref r) const {
  const Value& v = at(r);
  switch (v.kind) {
    case Kind::String: return "str '" + v.text.substr(0, 60) + "'";
    case Kind::Int: return "int " + std::to_string(v.i);
    case Kind::Global: return "global " + v.text;
    case Kind::Object: return v.text + " object";
    case Kind::Storage: return "storage '" + v.text + "'";
    default: return kind_name(v.kind);
  }
}

Unpickled unpickle(std::span<const std::byte> data, const std::string& name, Vocabulary vocabulary) {
  return Machine(data, name, vocabulary).run();
}

}  // namespace r3::pickle
