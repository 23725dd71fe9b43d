# Scoring against ground truth: pose and point-cloud metrics, ground-truth
# readers (COLMAP models), synthetic scenes with known cameras.
file(GLOB EVALUATION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_evaluation STATIC ${EVALUATION_SOURCES})
target_link_libraries(regist3r_evaluation PUBLIC regist3r_export regist3r_checkpoint regist3r_geometry regist3r_core
                      nlohmann_json::nlohmann_json)
