#pragma once
// The flags that name the three files of ASMK retrieval, declared once for
// every command that reads them (`retrieve`, `reconstruct`), as device_flag is.
#include <string>

#include "pipeline/image_retrieval.h"
#include "tools/flag_set.h"

namespace r3::tools {

template <class Settings>
FlagSpec<Settings> retrieval_checkpoint_flag(RetrievalFiles Settings::*files, bool required) {
  return {"retrieval", "RETRIEVAL.pth", "",
          "MASt3R retrieval checkpoint (RetrievalModel); its codebook <name up to the last _>_codebook.pkl is read "
          "from beside it",
          [files](Settings& s, const std::string& v) { (s.*files).retrieval = v; }, "", required};
}

template <class Settings>
FlagSpec<Settings> retrieval_backbone_flag(RetrievalFiles Settings::*files) {
  return {"retrieval-backbone", "MAST3R.pth", "args.pretrained of the retrieval checkpoint, beside it",
          "the MASt3R checkpoint whose encoder the retrieval head reads",
          [files](Settings& s, const std::string& v) { (s.*files).backbone = v; }};
}

template <class Settings>
FlagSpec<Settings> codebook_flag(RetrievalFiles Settings::*files) {
  return {"codebook", "FILE.pkl", "beside the retrieval checkpoint", "the ASMK codebook (asmk's pickle)",
          [files](Settings& s, const std::string& v) { (s.*files).codebook = v; }};
}

}  // namespace r3::tools
