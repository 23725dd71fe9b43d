# CPU geometry of the reconstruction: cameras, the registration tree and the
# affinity it is built from, focal estimation, PnP, similarity alignment,
# point clouds and their k-d tree.
file(GLOB GEOMETRY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_geometry STATIC ${GEOMETRY_SOURCES})
target_link_libraries(regist3r_geometry PUBLIC regist3r_core Eigen3::Eigen ${OpenCV_LIBS})
target_include_directories(regist3r_geometry SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
