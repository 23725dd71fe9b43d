#pragma once
// What the op code passes each embedded shader, gathered in one table so a
// test can hold every shaders/*.comp against its C++ mirror (the *_shader.h
// headers): the push-constant struct's size and the specialization ids its
// enum names, compared with the SPIR-V reflection.
#include <cstdint>
#include <set>
#include <string>
#include <vector>

namespace r3::ops {

struct ShaderContract {
  std::string shader;       // shaders/<shader>.comp
  std::string push_struct;  // the C++ struct's name, for messages
  uint32_t push_bytes = 0;  // sizeof that struct
  std::set<uint32_t> spec_ids;
};

// One entry per shader the ops dispatch.
const std::vector<ShaderContract>& shader_contracts();

// "" when `c` agrees with the shader's reflected interface, else what differs
// (naming the shader, the struct and both sizes or id sets).
std::string check_shader_contract(const ShaderContract& c);

}  // namespace r3::ops
