# Spreading the registration over several workers (Vulkan devices in one
# process, or MPI ranks): which subtrees each worker registers, what crosses
# between them, and the MPI job this process is part of.
file(GLOB DISTRIBUTION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(regist3r_distribution STATIC ${DISTRIBUTION_SOURCES})
target_link_libraries(regist3r_distribution PUBLIC regist3r_core)

# Several machines through MPI (Open MPI from Debian: libopenmpi-dev, openmpi-bin).
# Without it (the option off, or no MPI found) the build works and every run is
# a job of one process.
option(REGIST3R_WITH_MPI "build with MPI when it is found (mpirun -n R regist3r reconstruct ...)" ON)
if(REGIST3R_WITH_MPI)
  find_package(MPI COMPONENTS CXX)
endif()
if(REGIST3R_WITH_MPI AND MPI_CXX_FOUND)
  target_compile_definitions(regist3r_distribution PUBLIC REGIST3R_HAVE_MPI=1)
  target_link_libraries(regist3r_distribution PRIVATE MPI::MPI_CXX)
  set(REGIST3R_MPIEXEC "${MPIEXEC_EXECUTABLE}" CACHE INTERNAL "mpirun for the tests")
  message(STATUS "regist3r: MPI ${MPI_CXX_VERSION} (${MPIEXEC_EXECUTABLE})")
else()
  set(REGIST3R_MPIEXEC "" CACHE INTERNAL "mpirun for the tests")
  message(STATUS "regist3r: built without MPI (runs are one process; libopenmpi-dev adds mpirun support)")
endif()
