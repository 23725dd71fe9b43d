# Spreading the registration over several workers (Vulkan devices in one
# process, or MPI ranks): which subtrees each worker registers.
file(GLOB DISTRIBUTION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_distribution STATIC ${DISTRIBUTION_SOURCES})
target_link_libraries(regist3r_distribution PUBLIC regist3r_core)
