# test_image_mutants.c writes its Radiance base image with stb_image_write.
target_include_directories(test_image_mutants PRIVATE ${STB_INCLUDE_DIR})
