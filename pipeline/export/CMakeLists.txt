# What a reconstruction is written as: PLY, COLMAP (text and binary), cameras.json.
file(GLOB EXPORT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_export STATIC ${EXPORT_SOURCES})
target_link_libraries(regist3r_export PUBLIC regist3r_geometry regist3r_core PRIVATE nlohmann_json::nlohmann_json)
