// libFuzzer entry: the first byte picks a reader, the rest is its input. Any
// outcome other than success or r3::Error (a crash, a sanitizer report, another
// exception, a timeout, an allocation over -rss_limit_mb) is a finding.
//   fuzz_checkpoint -max_total_time=60 -rss_limit_mb=2048 CORPUS_DIR
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "model/architecture/model_config.h"
#include "model/checkpoint/checkpoint.h"
#include "model/checkpoint/numpy_pickle.h"
#include "model/checkpoint/pickle.h"
#include "model/checkpoint/pth_file.h"
#include "model/checkpoint/pth_zip.h"
#include "model/checkpoint/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const uint8_t which = data[0] % 6;
  auto bytes = std::make_shared<std::vector<std::byte>>(reinterpret_cast<const std::byte*>(data + 1),
                                                        reinterpret_cast<const std::byte*>(data + size));
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  try {
    switch (which) {
      case 0: r3::pickle::unpickle(*bytes, "fuzz"); break;
      case 1: {
        auto zip = r3::ZipArchive::parse("fuzz", bytes, bytes->data(), bytes->size());
        r3::PthContents c = r3::read_pth(zip);
        if (!c.constructor.empty())
          r3::assemble_checkpoint(r3::parse_constructor(c.constructor), c.constructor, std::move(c.weights), "fuzz", "pth");
        break;
      }
      case 2: {
        auto f = r3::SafetensorsFile::parse("fuzz", bytes, bytes->data(), bytes->size());
        auto ctor = f.metadata.find(r3::kMetaConstructor);
        if (ctor != f.metadata.end())
          r3::assemble_checkpoint(r3::parse_constructor(ctor->second), ctor->second,
                                  r3::WeightMap(f.tensors.begin(), f.tensors.end()), "fuzz", "safetensors");
        break;
      }
      case 3: r3::describe_config(r3::parse_constructor(text)); break;
      case 4: r3::parse_hf_config(text, "fuzz"); break;
      case 5: {  // a numpy pickle (the ASMK codebook): every array it builds is read
        const auto u = r3::pickle::unpickle(*bytes, "fuzz", r3::pickle::Vocabulary::NumpyArrays);
        for (size_t r = 0; r < u.values.size(); ++r)
          if (u.values[r].kind == r3::pickle::Kind::Object && u.values[r].text == "numpy.ndarray")
            r3::ndarray_tensor(u, r3::pickle::Ref(r), "fuzz");
        break;
      }
    }
  } catch (const r3::Error&) {
  }
  return 0;
}
