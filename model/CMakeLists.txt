file(GLOB MODEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/*/*.cpp)
add_library(regist3r_model STATIC ${MODEL_SOURCES})
target_include_directories(regist3r_model PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(regist3r_model PUBLIC regist3r_runtime nlohmann_json::nlohmann_json Eigen3::Eigen)
