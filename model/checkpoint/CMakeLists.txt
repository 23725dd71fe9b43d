# Checkpoint files (Vulkan-free): the restricted unpickler, torch.save zip and
# legacy files, safetensors, Hugging Face folders, and the writers.
file(GLOB CHECKPOINT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_checkpoint STATIC ${CHECKPOINT_SOURCES})
target_link_libraries(regist3r_checkpoint PUBLIC regist3r_architecture regist3r_core PRIVATE nlohmann_json::nlohmann_json)
