add_subdirectory(architecture)
add_subdirectory(checkpoint)

# The networks on the device: weights and their residency, activation memory,
# encoder, decoder and head blocks, DUSt3R and Regist3R.
file(GLOB MODEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_model STATIC ${MODEL_SOURCES})
target_link_libraries(regist3r_model PUBLIC regist3r_checkpoint regist3r_architecture regist3r_runtime
                      nlohmann_json::nlohmann_json Eigen3::Eigen)

# MASt3R retrieval: the retrieval head on the host (Vulkan-free) and the
# MASt3R encoder on the device.
add_subdirectory(retrieval)
