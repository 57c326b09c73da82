# test_session_scenes.c reads the 7-Scenes PNGs with its own small stb_image loader.
target_include_directories(test_session_scenes PRIVATE ${STB_INCLUDE_DIR})
