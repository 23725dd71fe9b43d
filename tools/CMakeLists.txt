# The `regist3r` executable: one file per subcommand (cmd_*.cpp), dispatched from main.cpp.
file(GLOB TOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/bench/*.cpp)
add_executable(regist3r ${TOOL_SOURCES})
target_link_libraries(regist3r PRIVATE regist3r_pipeline regist3r_evaluation regist3r_model regist3r_runtime)
set_target_properties(regist3r PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_compile_definitions(regist3r PRIVATE REGIST3R_VERSION="${PROJECT_VERSION}")
target_include_directories(regist3r SYSTEM PRIVATE ${NANOFLANN_INCLUDE_DIR})
