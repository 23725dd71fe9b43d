#include "runtime/spirv_reflect.h"

#include <algorithm>
#include <functional>
#include <unordered_map>
#include <vector>

#include "core/error.h"

namespace r3 {
namespace {

// SPIR-V opcodes, decorations and storage classes used below (SPIR-V 1.x spec).
enum : uint32_t {
  OpTypeInt = 21, OpTypeFloat = 22, OpTypeVector = 23, OpTypeMatrix = 24, OpTypeImage = 25,
  OpTypeSampledImage = 27, OpTypeArray = 28, OpTypeRuntimeArray = 29, OpTypeStruct = 30,
  OpTypePointer = 32, OpConstant = 43, OpVariable = 59, OpDecorate = 71, OpMemberDecorate = 72,
};
enum : uint32_t { DecSpecId = 1, DecBlock = 2, DecBufferBlock = 3, DecArrayStride = 6, DecNonWritable = 24,
                  DecNonReadable = 25, DecBinding = 33, DecDescriptorSet = 34, DecOffset = 35 };
enum : uint32_t { ScUniformConstant = 0, ScUniform = 2, ScPushConstant = 9, ScStorageBuffer = 12 };
constexpr uint32_t kDimBuffer = 5;

struct Type {
  uint32_t op = 0;
  std::vector<uint32_t> operands;  // words after the result id
};

}  // namespace

const char* binding_kind_name(BindingKind k) {
  switch (k) {
    case BindingKind::StorageBuffer: return "storage buffer";
    case BindingKind::UniformBuffer: return "uniform buffer";
    case BindingKind::UniformTexelBuffer: return "uniform texel buffer";
    case BindingKind::StorageTexelBuffer: return "storage texel buffer";
  }
  return "?";
}

VkDescriptorType descriptor_type_of(BindingKind k) {
  switch (k) {
    case BindingKind::StorageBuffer: return VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
    case BindingKind::UniformBuffer: return VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER;
    case BindingKind::UniformTexelBuffer: return VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER;
    case BindingKind::StorageTexelBuffer: return VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER;
  }
  return VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
}

ShaderInterface reflect_spirv(std::span<const uint32_t> code, const std::string& name) {
  auto fail = [&](const std::string& why) { return Error("shader " + name + ": " + why); };
  if (code.size() < 5 || code[0] != 0x07230203u) throw fail("not a SPIR-V module");

  std::unordered_map<uint32_t, Type> types;
  std::unordered_map<uint32_t, uint32_t> constants;  // id -> 32-bit value
  struct Var { uint32_t ptr_type, storage; };
  std::unordered_map<uint32_t, Var> vars;
  std::unordered_map<uint32_t, std::map<uint32_t, uint32_t>> decos;  // id -> decoration -> literal
  std::unordered_map<uint32_t, std::map<uint32_t, std::map<uint32_t, uint32_t>>> member_decos;

  for (size_t i = 5; i < code.size();) {
    uint32_t op = code[i] & 0xffff, wc = code[i] >> 16;
    if (wc == 0 || i + wc > code.size()) throw fail("truncated instruction");
    const uint32_t* w = &code[i];
    switch (op) {
      case OpTypeInt: case OpTypeFloat: case OpTypeVector: case OpTypeMatrix: case OpTypeImage:
      case OpTypeSampledImage: case OpTypeArray: case OpTypeRuntimeArray: case OpTypeStruct:
      case OpTypePointer:
        types[w[1]] = Type{op, std::vector<uint32_t>(w + 2, w + wc)};
        break;
      case OpConstant:
        if (wc >= 4) constants[w[2]] = w[3];
        break;
      case OpVariable:
        vars[w[2]] = Var{w[1], w[3]};
        break;
      case OpDecorate:
        decos[w[1]][w[2]] = wc > 3 ? w[3] : 1;
        break;
      case OpMemberDecorate:
        member_decos[w[1]][w[2]][w[3]] = wc > 4 ? w[4] : 1;
        break;
      default: break;
    }
    i += wc;
  }

  // Byte size of a push-constant member type (scalars, vectors, matrices, arrays, structs).
  std::function<uint32_t(uint32_t)> type_size = [&](uint32_t id) -> uint32_t {
    auto it = types.find(id);
    if (it == types.end()) throw fail("unknown type id in push constants");
    const Type& t = it->second;
    switch (t.op) {
      case OpTypeInt: case OpTypeFloat: return t.operands[0] / 8;
      case OpTypeVector: case OpTypeMatrix: return type_size(t.operands[0]) * t.operands[1];
      case OpTypeArray: {
        uint32_t n = constants.count(t.operands[1]) ? constants[t.operands[1]] : 0;
        uint32_t stride = decos[id].count(DecArrayStride) ? decos[id][DecArrayStride] : type_size(t.operands[0]);
        return n * stride;
      }
      case OpTypeStruct: {
        uint32_t size = 0;
        for (uint32_t m = 0; m < t.operands.size(); ++m) {
          auto& md = member_decos[id][m];
          uint32_t off = md.count(DecOffset) ? md[DecOffset] : 0;
          size = std::max(size, off + type_size(t.operands[m]));
        }
        return size;
      }
      default: throw fail("unsupported type in push constants");
    }
  };

  ShaderInterface out;
  for (auto& [id, d] : decos)
    if (d.count(DecSpecId)) out.spec_ids.insert(d[DecSpecId]);

  for (auto& [id, var] : vars) {
    auto pt = types.find(var.ptr_type);
    if (pt == types.end() || pt->second.op != OpTypePointer) continue;
    uint32_t pointee = pt->second.operands[1];
    if (var.storage == ScPushConstant) {
      out.push_constant_bytes = type_size(pointee);
      continue;
    }
    if (var.storage != ScUniformConstant && var.storage != ScUniform && var.storage != ScStorageBuffer) continue;
    auto& d = decos[id];
    if (!d.count(DecBinding)) continue;
    uint32_t set = d.count(DecDescriptorSet) ? d[DecDescriptorSet] : 0;
    uint32_t binding = d[DecBinding];
    if (set != 0) throw fail("binding " + std::to_string(binding) + " uses descriptor set " + std::to_string(set) +
                             "; only set 0 is supported");
    // Arrays of descriptors are not used by our kernels.
    auto ty = types.find(pointee);
    if (ty == types.end()) throw fail("binding " + std::to_string(binding) + " has an unknown type");
    ShaderBinding b;
    const Type& t = ty->second;
    if (t.op == OpTypeStruct) {
      bool buffer_block = decos[pointee].count(DecBufferBlock) != 0;
      if (var.storage == ScStorageBuffer || buffer_block) {
        b.kind = BindingKind::StorageBuffer;
        bool all_nonwritable = !t.operands.empty(), all_nonreadable = !t.operands.empty();
        for (uint32_t m = 0; m < t.operands.size(); ++m) {
          auto& md = member_decos[pointee][m];
          all_nonwritable &= md.count(DecNonWritable) != 0;
          all_nonreadable &= md.count(DecNonReadable) != 0;
        }
        b.writable = !(all_nonwritable || d.count(DecNonWritable));
        b.readable = !(all_nonreadable || d.count(DecNonReadable));
      } else {
        b.kind = BindingKind::UniformBuffer;
      }
    } else {
      const Type* img = &t;
      bool sampled_image = false;
      if (t.op == OpTypeSampledImage) {
        auto it = types.find(t.operands[0]);
        if (it == types.end()) throw fail("binding " + std::to_string(binding) + ": bad sampled image");
        img = &it->second;
        sampled_image = true;
      }
      // OpTypeImage operands: sampled type, dim, depth, arrayed, ms, sampled, format
      if (img->op != OpTypeImage || img->operands.size() < 7 || img->operands[1] != kDimBuffer)
        throw fail("binding " + std::to_string(binding) + " is not a buffer, texel buffer or uniform block");
      if (sampled_image || img->operands[5] == 1) {
        b.kind = BindingKind::UniformTexelBuffer;
      } else {
        b.kind = BindingKind::StorageTexelBuffer;
        b.writable = !d.count(DecNonWritable);
        b.readable = !d.count(DecNonReadable);
      }
    }
    out.bindings[binding] = b;
  }
  return out;
}

}  // namespace r3
