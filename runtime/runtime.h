#pragma once
// Umbrella header of the Vulkan compute runtime.
