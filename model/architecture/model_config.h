#pragma once
// The model constructor as a checkpoint records it: the Python call string in
// `ckpt['args'].model` ("Regist3R(enc_depth=24, ..., depth_mode=('exp', -inf, inf))")
// or the kwargs of a Hugging Face config.json. Parsed as data, never evaluated.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace r3 {

// A Python literal: None, bool, int, float (inf/-inf/nan included), str, tuple, list.
struct ConfigValue {
  enum class Type { None, Bool, Int, Float, String, Tuple, List };
  Type type = Type::None;
  bool b = false;
  int64_t i = 0;
  double f = 0;
  std::string s;
  std::vector<ConfigValue> items;

  bool is_number() const { return type == Type::Int || type == Type::Float || type == Type::Bool; }
  bool is_sequence() const { return type == Type::Tuple || type == Type::List; }
  double number() const { return type == Type::Float ? f : double(type == Type::Bool ? int64_t(b) : i); }
  std::string repr() const;  // Python repr: 'RoPE100', (512, 512), inf, True
};

struct ModelConfig {
  std::string class_name;  // "AsymmetricCroCo3DStereo", "Regist3R"; empty from a config.json
  std::vector<std::pair<std::string, ConfigValue>> kwargs;

  const ConfigValue* find(const std::string& name) const;  // the last binding, or nullptr
  // Typed access with the class default; throws r3::Error naming the argument on a wrong type.
  int64_t get_int(const std::string& name, int64_t def) const;
  double get_number(const std::string& name, double def) const;
  std::string get_string(const std::string& name, const std::string& def) const;
  bool get_bool(const std::string& name, bool def) const;
  void set(const std::string& name, ConfigValue v);  // replaces or appends
  std::string to_python() const;                     // "Class(k=v, ...)"
};

// Parses "Name(key=value, ...)": keyword arguments only, values as in ConfigValue
// (also `float('inf')`). Throws r3::Error quoting the position of the first problem.
ModelConfig parse_constructor(const std::string& text);

// Parses a Hugging Face config.json (JSON extended with Infinity, -Infinity and NaN,
// as Python's json module writes them). `source` names the file in messages.
ModelConfig parse_hf_config(const std::string& json_text, const std::string& source);

ConfigValue config_int(int64_t v);
ConfigValue config_float(double v);
ConfigValue config_string(std::string v);
ConfigValue config_bool(bool v);

}  // namespace r3
