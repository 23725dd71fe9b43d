#pragma once
// A restricted unpickler for torch checkpoints. It understands the opcodes of
// pickle protocols 0 to 5 but calls nothing: the only globals it accepts are
// the few a state dict is made of (collections.OrderedDict, torch's tensor
// rebuild functions and storage classes, argparse.Namespace and a handful of
// builtins), and it interprets those itself. Any other global (os.system,
// builtins.eval, ...) is refused with an error naming it.
//
// The result is a flat arena of values referenced by index, so shared and even
// cyclic references (legal in pickle) cost nothing and cannot recurse.
//
// A second vocabulary reads plain pickles of numpy arrays (the asmk codebook):
// there the only globals are numpy's own reduce protocol
// (numpy.core.multiarray._reconstruct, numpy.ndarray, numpy.dtype,
// numpy.core.multiarray.scalar); arrays come out as objects whose BUILD state
// is kept as data (model/checkpoint/numpy_pickle.h interprets it).
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/host_tensor.h"

namespace r3::pickle {

using Ref = int32_t;  // index into Unpickled::values

enum class Kind : uint8_t {
  None, Bool, Int, Float, String, Bytes, Tuple, List, Dict, Set,
  Global,   // a whitelisted class or function, `text` = "module.name"
  Object,   // an instance (argparse.Namespace, numpy.ndarray, numpy.dtype): class in `text`,
            // attributes in `attrs`; numpy objects keep their BUILD state in `state`
  Storage,  // a torch storage from a persistent id: key in `text`
  Tensor,   // the result of torch._utils._rebuild_tensor_v2
};
const char* kind_name(Kind k);

struct Value {
  Kind kind = Kind::None;
  int64_t i = 0;                 // Bool, Int
  double f = 0;                  // Float
  std::string text;              // String, Bytes, Global, Object class, Storage key
  std::vector<Ref> items;        // Tuple/List/Set elements; Dict: key0, value0, key1, value1, ...
  std::vector<Ref> attrs;        // Object and Dict attributes set by BUILD: name0, value0, ...
  // Storage
  DType dtype = DType::F32;
  int64_t numel = 0;             // elements of `dtype`
  std::string location;          // "cpu", "cuda:0"
  // Tensor
  Ref storage = -1;
  int64_t storage_offset = 0;    // in elements
  std::vector<int64_t> shape, stride;
  // numpy.ndarray / numpy.dtype objects: the tuple BUILD gave them (-1 before);
  // numpy.dtype also keeps its type string ('f4') in `text2`.
  Ref state = -1;
  std::string text2;
};

// Which globals a pickle may name.
enum class Vocabulary {
  TorchCheckpoint,  // state dicts: OrderedDict, torch tensors and storages, argparse.Namespace
  NumpyArrays,      // plain pickles of numpy arrays (numpy's reduce protocol only)
};

struct Unpickled {
  std::vector<Value> values;
  Ref root = -1;

  const Value& at(Ref r) const { return values.at(size_t(r)); }
  // Dict lookup by string key (the last binding wins, as in Python); -1 if absent.
  Ref dict_get(Ref dict, std::string_view key) const;
  Ref attr_get(Ref obj, std::string_view name) const;
  std::string describe(Ref r) const;  // "OrderedDict", "str 'abc'", ... for messages
};

// Throws r3::Error("<name>: ...") on malformed input or a refused global.
// `name` only labels messages (for example "model.pth:archive/data.pkl").
Unpickled unpickle(std::span<const std::byte> data, const std::string& name,
                   Vocabulary vocabulary = Vocabulary::TorchCheckpoint);

// Whether a "module.name" global is on the whitelist (exposed for tests).
bool global_allowed(std::string_view module, std::string_view name,
                    Vocabulary vocabulary = Vocabulary::TorchCheckpoint);

}  // namespace r3::pickle
