# The RetrievalModel head of MASt3R (whitening, projector, attention, top-nfeat)
# on the host: no Vulkan.
add_library(regist3r_retrieval_head STATIC retrieval_head.cpp)
target_link_libraries(regist3r_retrieval_head PUBLIC regist3r_checkpoint Eigen3::Eigen)
# The MASt3R encoder (the backbone of retrieval) on the device.
add_library(regist3r_retrieval_encoder STATIC mast3r_encoder.cpp)
target_link_libraries(regist3r_retrieval_encoder PUBLIC regist3r_model)
