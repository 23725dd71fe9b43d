#include "model/architecture/model_config.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace r3 {
namespace {

std::string python_float(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[40];
  for (int prec = 1; prec <= 17; ++prec) {  // shortest text that reads back exactly, like Python's repr
    std::snprintf(buf, sizeof buf, "%.*g", prec, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  std::string s = buf;
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  return s;
}

std::string python_string(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'' || c == '\\') out.push_back('\\');
    if (c == '\n') { out += "\\n"; continue; }
    out.push_back(c);
  }
  return out + "'";
}

class ConstructorParser {
 public:
  explicit ConstructorParser(const std::string& t) : t_(t) {}

  ModelConfig parse() {
    ModelConfig c;
    skip();
    c.class_name = identifier();
    if (c.class_name.empty()) fail("expected a class name");
    while (peek() == '.') {  // dust3r.model.AsymmetricCroCo3DStereo(...)
      ++p_;
      c.class_name = identifier();
      if (c.class_name.empty()) fail("expected a name after '.'");
    }
    expect('(');
    while (peek() != ')') {
      std::string key = identifier();
      if (key.empty()) fail("expected a keyword argument (positional arguments are not supported)");
      expect('=');
      c.kwargs.emplace_back(key, value(0));
      if (peek() == ',') ++p_;
      else if (peek() != ')') fail("expected ',' or ')'");
    }
    ++p_;
    if (peek() != 0) fail("unexpected text after the closing ')'");
    return c;
  }

 private:
  const std::string& t_;
  size_t p_ = 0;

  [[noreturn]] void fail(const std::string& why) const {
    throw Error("model constructor '" + t_.substr(0, 400) + "': " + why + " at character " + std::to_string(p_));
  }
  void skip() {
    while (p_ < t_.size() && std::isspace(uint8_t(t_[p_]))) ++p_;
  }
  char peek() {
    skip();
    return p_ < t_.size() ? t_[p_] : 0;
  }
  void expect(char c) {
    if (peek() != c) fail(std::string("expected '") + c + "'");
    ++p_;
  }
  std::string identifier() {
    skip();
    size_t b = p_;
    if (p_ < t_.size() && (std::isalpha(uint8_t(t_[p_])) || t_[p_] == '_'))
      while (p_ < t_.size() && (std::isalnum(uint8_t(t_[p_])) || t_[p_] == '_')) ++p_;
    return t_.substr(b, p_ - b);
  }
  std::string quoted() {
    const char q = t_[p_++];
    std::string s;
    while (true) {
      if (p_ >= t_.size()) fail("unterminated string");
      char c = t_[p_++];
      if (c == q) break;
      if (c == '\\') {
        if (p_ >= t_.size()) fail("unterminated string");
        char e = t_[p_++];
        s.push_back(e == 'n' ? '\n' : e == 't' ? '\t' : e);
      } else {
        s.push_back(c);
      }
    }
    return s;
  }

  ConfigValue value(int depth) {
    if (depth > 32) fail("nesting too deep");
    ConfigValue v;
    char c = peek();
    if (c == '\'' || c == '"') {
      v.type = ConfigValue::Type::String;
      v.s = quoted();
      return v;
    }
    if (c == '(' || c == '[') {
      const char close = c == '(' ? ')' : ']';
      ++p_;
      v.type = c == '(' ? ConfigValue::Type::Tuple : ConfigValue::Type::List;
      bool comma = false;
      while (peek() != close) {
        v.items.push_back(value(depth + 1));
        if (peek() == ',') { ++p_; comma = true; }
        else if (peek() != close) fail(std::string("expected ',' or '") + close + "'");
      }
      ++p_;
      if (c == '(' && v.items.size() == 1 && !comma) return v.items[0];  // (x) is x
      return v;
    }
    if (c == '-' || c == '+' || std::isdigit(uint8_t(c)) || c == '.') {
      size_t b = p_;
      bool neg = c == '-';
      if (c == '-' || c == '+') ++p_;
      if (identifier_is("inf")) return config_float(neg ? -INFINITY : INFINITY);
      while (p_ < t_.size() && (std::isalnum(uint8_t(t_[p_])) || t_[p_] == '.' || t_[p_] == '_' ||
                                ((t_[p_] == '-' || t_[p_] == '+') && (t_[p_ - 1] == 'e' || t_[p_ - 1] == 'E'))))
        ++p_;
      std::string num = t_.substr(b, p_ - b);
      num.erase(std::remove(num.begin(), num.end(), '_'), num.end());
      char* end = nullptr;
      errno = 0;
      if (num.find_first_of(".eE") == std::string::npos) {
        long long i = std::strtoll(num.c_str(), &end, 10);
        if (*end || errno) fail("bad integer '" + num + "'");
        return config_int(i);
      }
      double f = std::strtod(num.c_str(), &end);
      if (*end) fail("bad number '" + num + "'");
      return config_float(f);
    }
    std::string id = identifier();
    if (id == "inf") return config_float(INFINITY);
    if (id == "nan") return config_float(NAN);
    if (id == "True" || id == "False") return config_bool(id == "True");
    if (id == "None") return v;
    if (id == "float") {  // float('inf'), float('-inf'), float('nan'), float(3)
      expect('(');
      ConfigValue arg = value(depth + 1);
      expect(')');
      if (arg.is_number()) return config_float(arg.number());
      if (arg.type == ConfigValue::Type::String) {
        std::string s = arg.s;
        for (auto& ch : s) ch = char(std::tolower(uint8_t(ch)));
        if (s == "inf" || s == "+inf" || s == "infinity") return config_float(INFINITY);
        if (s == "-inf" || s == "-infinity") return config_float(-INFINITY);
        if (s == "nan") return config_float(NAN);
      }
      fail("unsupported float(...) argument");
    }
    fail(id.empty() ? "expected a value" : "unsupported value '" + id + "' (only literals are accepted)");
  }
  bool identifier_is(const char* word) {
    size_t n = std::strlen(word);
    if (t_.compare(p_, n, word) == 0 && (p_ + n >= t_.size() || !std::isalnum(uint8_t(t_[p_ + n])))) {
      p_ += n;
      return true;
    }
    return false;
  }
};

ConfigValue from_json(const nlohmann::ordered_json& j, const std::string& source, int depth) {
  if (depth > 32) throw Error(source + ": config nesting too deep");
  ConfigValue v;
  if (j.is_null()) return v;
  if (j.is_boolean()) return config_bool(j.get<bool>());
  if (j.is_number_integer()) return config_int(j.get<int64_t>());
  if (j.is_number()) return config_float(j.get<double>());
  if (j.is_string()) {
    const std::string& s = j.get_ref<const std::string&>();
    if (s == "\x01inf") return config_float(INFINITY);
    if (s == "\x01-inf") return config_float(-INFINITY);
    if (s == "\x01nan") return config_float(NAN);
    return config_string(s);
  }
  if (j.is_array()) {
    v.type = ConfigValue::Type::List;
    for (const auto& e : j) v.items.push_back(from_json(e, source, depth + 1));
    return v;
  }
  throw Error(source + ": unsupported config value " + j.dump().substr(0, 80));
}

}  // namespace

ConfigValue config_int(int64_t v) {
  ConfigValue c;
  c.type = ConfigValue::Type::Int;
  c.i = v;
  return c;
}
ConfigValue config_float(double v) {
  ConfigValue c;
  c.type = ConfigValue::Type::Float;
  c.f = v;
  return c;
}
ConfigValue config_string(std::string v) {
  ConfigValue c;
  c.type = ConfigValue::Type::String;
  c.s = std::move(v);
  return c;
}
ConfigValue config_bool(bool v) {
  ConfigValue c;
  c.type = ConfigValue::Type::Bool;
  c.b = v;
  return c;
}

std::string ConfigValue::repr() const {
  switch (type) {
    case Type::None: return "None";
    case Type::Bool: return b ? "True" : "False";
    case Type::Int: return std::to_string(i);
    case Type::Float: return python_float(f);
    case Type::String: return python_string(s);
    case Type::Tuple:
    case Type::List: {
      std::string out = type == Type::Tuple ? "(" : "[";
      for (size_t k = 0; k < items.size(); ++k) out += (k ? ", " : "") + items[k].repr();
      if (type == Type::Tuple && items.size() == 1) out += ",";
      return out + (type == Type::Tuple ? ")" : "]");
    }
  }
  return "?";
}

const ConfigValue* ModelConfig::find(const std::string& name) const {
  const ConfigValue* found = nullptr;
  for (auto& [k, v] : kwargs)
    if (k == name) found = &v;
  return found;
}

int64_t ModelConfig::get_int(const std::string& name, int64_t def) const {
  const ConfigValue* v = find(name);
  if (!v) return def;
  if (v->type == ConfigValue::Type::Int) return v->i;
  if (v->type == ConfigValue::Type::Float && v->f == std::floor(v->f) && std::abs(v->f) < 1e15) return int64_t(v->f);
  throw Error("model config: " + name + "=" + v->repr() + " is not an integer");
}

double ModelConfig::get_number(const std::string& name, double def) const {
  const ConfigValue* v = find(name);
  if (!v) return def;
  if (!v->is_number()) throw Error("model config: " + name + "=" + v->repr() + " is not a number");
  return v->number();
}

std::string ModelConfig::get_string(const std::string& name, const std::string& def) const {
  const ConfigValue* v = find(name);
  if (!v) return def;
  if (v->type != ConfigValue::Type::String) throw Error("model config: " + name + "=" + v->repr() + " is not a string");
  return v->s;
}

bool ModelConfig::get_bool(const std::string& name, bool def) const {
  const ConfigValue* v = find(name);
  if (!v) return def;
  if (v->type == ConfigValue::Type::Bool) return v->b;
  if (v->type == ConfigValue::Type::Int) return v->i != 0;
  throw Error("model config: " + name + "=" + v->repr() + " is not a boolean");
}

void ModelConfig::set(const std::string& name, ConfigValue v) {
  for (auto& [k, old] : kwargs)
    if (k == name) { old = v; return; }
  kwargs.emplace_back(name, std::move(v));
}

std::string ModelConfig::to_python() const {
  std::string out = class_name + "(";
  for (size_t k = 0; k < kwargs.size(); ++k) out += (k ? ", " : "") + kwargs[k].first + "=" + kwargs[k].second.repr();
  return out + ")";
}

ModelConfig parse_constructor(const std::string& text) { return ConstructorParser(text).parse(); }

ModelConfig parse_hf_config(const std::string& json_text, const std::string& source) {
  // Python's json writes the non-standard tokens Infinity, -Infinity and NaN; turn them
  // into marked strings outside string literals so a standard parser accepts the text.
  std::string fixed;
  fixed.reserve(json_text.size());
  bool in_string = false;
  for (size_t k = 0; k < json_text.size(); ++k) {
    char c = json_text[k];
    if (in_string) {
      fixed.push_back(c);
      if (c == '\\' && k + 1 < json_text.size()) fixed.push_back(json_text[++k]);
      else if (c == '"') in_string = false;
      continue;
    }
    if (c == '"') { in_string = true; fixed.push_back(c); continue; }
    auto word = [&](const char* w, const char* rep) {
      size_t n = std::strlen(w);
      if (json_text.compare(k, n, w) != 0) return false;
      fixed += rep;
      k += n - 1;
      return true;
    };
    if (word("-Infinity", "\"\\u0001-inf\"") || word("Infinity", "\"\\u0001inf\"") || word("NaN", "\"\\u0001nan\""))
      continue;
    fixed.push_back(c);
  }
  nlohmann::ordered_json j;
  try {
    j = nlohmann::ordered_json::parse(fixed);
  } catch (const std::exception& e) {
    throw Error(source + ": not valid JSON: " + e.what());
  }
  if (!j.is_object()) throw Error(source + ": config is not a JSON object");
  ModelConfig c;
  for (auto it = j.begin(); it != j.end(); ++it) c.kwargs.emplace_back(it.key(), from_json(it.value(), source, 0));
  return c;
}

}  // namespace r3
