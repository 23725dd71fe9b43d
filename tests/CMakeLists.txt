find_package(GTest REQUIRED)

# Shared test support: golden-case lookup, comparison measures, a Vulkan context
# with the Khronos validation layer that fails the run on any message.
file(GLOB TEST_SUPPORT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/support/*.cpp)
add_library(regist3r_test_support STATIC ${TEST_SUPPORT_SOURCES})
target_link_libraries(regist3r_test_support PUBLIC regist3r_pipeline regist3r_model regist3r_runtime GTest::gtest)
target_compile_definitions(regist3r_test_support PUBLIC
  REGIST3R_DEFAULT_GOLDEN_DIR="${REGIST3R_DEFAULT_GOLDEN_DIR}"
  REGIST3R_BINARY="$<TARGET_FILE:regist3r>")

# One executable (and one ctest entry) per tests/test_*.cpp.
file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE regist3r_test_support)
  add_dependencies(${name} regist3r)
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES TIMEOUT 1800)
endforeach()
