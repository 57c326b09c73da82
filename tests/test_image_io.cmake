# test_image_io.cpp writes reference EXR files with the OpenEXR C++ API and reads
# Radiance files with stb_image (independent decoders).
target_link_libraries(test_image_io PRIVATE OpenEXR::OpenEXR)
target_include_directories(test_image_io PRIVATE ${STB_INCLUDE_DIR})
