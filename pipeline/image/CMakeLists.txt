# Image files in, network inputs out: decoding (JPEG through libjpeg-turbo and
# PNG through libpng directly, the other formats through OpenCV), EXIF
# orientation, the official resize and crop (PIL's resampling reproduced).
file(GLOB IMAGE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_image STATIC ${IMAGE_SOURCES})
target_link_libraries(regist3r_image PUBLIC regist3r_core Eigen3::Eigen ${OpenCV_LIBS} PRIVATE JPEG::JPEG PNG::PNG)
target_include_directories(regist3r_image SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
