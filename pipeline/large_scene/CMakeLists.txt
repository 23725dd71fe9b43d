# Large scenes (paper appendix): keyframe selection and keyframe pointmaps
# made elsewhere for the hierarchical forest, and the K-root pose ensemble.
file(GLOB LARGE_SCENE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_large_scene STATIC ${LARGE_SCENE_SOURCES})
target_link_libraries(regist3r_large_scene PUBLIC regist3r_geometry regist3r_checkpoint regist3r_core Eigen3::Eigen
                      PRIVATE nlohmann_json::nlohmann_json)
