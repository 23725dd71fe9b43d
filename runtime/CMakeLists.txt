file(GLOB RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/ops/*.cpp)
add_library(regist3r_runtime STATIC ${RUNTIME_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/runtime.h)
set_target_properties(regist3r_runtime PROPERTIES LINKER_LANGUAGE CXX)
target_link_libraries(regist3r_runtime PUBLIC regist3r_core Vulkan::Vulkan regist3r_shaders Threads::Threads
                      PRIVATE nlohmann_json::nlohmann_json)
