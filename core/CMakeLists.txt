# Vulkan-free basics every room uses: errors, element types, host tensors,
# parallel loops, byte and shape formatting.
file(GLOB CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_core STATIC ${CORE_SOURCES})
target_include_directories(regist3r_core PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(regist3r_core PUBLIC Threads::Threads)
