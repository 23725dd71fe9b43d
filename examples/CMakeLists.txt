# The bundled example's images (examples/room/*.jpg) are rendered by this program
# from the closed-form synthetic room of pipeline/evaluation; it is built only on
# request (they are committed):
#   cmake --build build --target make_example_images && build/examples/make_example_images examples/room
add_executable(make_example_images EXCLUDE_FROM_ALL make_example_images.cpp)
target_link_libraries(make_example_images PRIVATE regist3r_evaluation ${OpenCV_LIBS})
target_include_directories(make_example_images PRIVATE ${CMAKE_SOURCE_DIR})
