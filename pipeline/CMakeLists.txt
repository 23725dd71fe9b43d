add_subdirectory(image)
add_subdirectory(geometry)
add_subdirectory(export)
add_subdirectory(evaluation)
add_subdirectory(run)
add_subdirectory(distribution)
add_subdirectory(large_scene)
add_subdirectory(retrieval)

# The reconstruction itself: images through the networks down the registration
# tree, and the output folder it writes.
file(GLOB PIPELINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_pipeline STATIC ${PIPELINE_SOURCES})
target_link_libraries(regist3r_pipeline PUBLIC regist3r_model regist3r_image regist3r_geometry regist3r_export
                      regist3r_large_scene regist3r_distribution regist3r_run regist3r_retrieval regist3r_retrieval_head
                      regist3r_retrieval_encoder
                      Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json)
