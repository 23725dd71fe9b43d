#include "model/network_from_checkpoint.h"

#include "model/networks.h"

namespace r3 {

LoadedModel load_model(const std::string& path) {
  LoadedModel m;
  m.checkpoint = std::make_shared<Checkpoint>(load_checkpoint(path));
  m.config = m.checkpoint->desc;
  require_runnable(m.config);
  return m;
}

}  // namespace r3
