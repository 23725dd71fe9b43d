# ASMK image retrieval on the host (codebook, nearest centroids, binary
# aggregation, selective match kernel, score matrix): no Vulkan.
file(GLOB RETRIEVAL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_retrieval STATIC ${RETRIEVAL_SOURCES})
target_link_libraries(regist3r_retrieval PUBLIC regist3r_checkpoint regist3r_core Eigen3::Eigen)
