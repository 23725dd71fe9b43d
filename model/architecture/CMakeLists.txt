# What a network is (Vulkan-free): constructor arguments, the architecture
# description derived from them and checked against a checkpoint's tensors,
# FLOP counts.
file(GLOB ARCHITECTURE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_architecture STATIC ${ARCHITECTURE_SOURCES})
target_link_libraries(regist3r_architecture PUBLIC regist3r_core PRIVATE nlohmann_json::nlohmann_json)
