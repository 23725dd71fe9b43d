# What a network is (Vulkan-free): constructor arguments, the architecture
# description derived from them and checked against a checkpoint's tensors,
# the weight table, FLOP counts, and the host-side input normalisation that is
# part of Regist3R's definition (its reference pointmap and fed-back confidence).
file(GLOB ARCHITECTURE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_architecture STATIC ${ARCHITECTURE_SOURCES})
target_link_libraries(regist3r_architecture PUBLIC regist3r_core Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json)
