#include "model/architecture/network_config.h"

namespace r3 {

NetworkConfig NetworkConfig::official(NetworkKind kind) {
  NetworkConfig c;
  c.kind = kind;
  return c;
}

}  // namespace r3
