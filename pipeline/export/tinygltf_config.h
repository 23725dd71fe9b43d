#pragma once
// tinygltf (Debian libtinygltf-dev, header-only) as this project compiles it:
// without its image codecs, since scene.glb carries no textures. Every file that
// uses tinygltf includes it through here, so that the inline defaults of its
// classes agree everywhere; export_glb.cpp compiles the implementation.
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include <tiny_gltf.h>
