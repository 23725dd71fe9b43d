#pragma once
// Umbrella header of the Vulkan compute runtime.
#include "runtime/buffer.h"
#include "runtime/command_stream.h"
#include "runtime/context.h"
#include "runtime/kernel.h"
