# platform.cmake — every platform-dependent choice of the build, in one place, so that
# tests/test_platform.sh can check it here without an NDK or Xcode (it includes this file
# in `cmake -P` mode with CMAKE_SYSTEM_NAME set to Android, iOS, Linux and a mock NDK
# sysroot). docs/PLATFORMS.md says how each platform is built and what was tested.
#
#   dynem_platform_defaults()   DYNEM_PLATFORM (Android, iOS, Linux, ...) and the defaults
#                               of the options it decides:
#                               DYNEM_DEFAULT_WITH_BAKE   OFF on Android and iOS: a phone
#                                 app ships the runtime (no Embree, glTF writer, Draco
#                                 encoder); the bake runs offline on a desktop.
#                               DYNEM_DEFAULT_SHARED_LIBS OFF on iOS: Unity links native
#                                 plugins there statically (DllImport("__Internal")), so
#                                 UnityPluginLoad/Unload must be in libdynem.a.
#   dynem_platform_gl()         the GL stack of the CLI and the GL tests as two interface
#                               targets, dynem_platform::egl and dynem_platform::gles:
#                               Android: libEGL and libGLESv3 of the NDK sysroot (the NDK
#                                 ships no .pc files; find_library searches the sysroot of
#                                 the android.toolchain.cmake toolchain);
#                               iOS: the OpenGLES framework (there is no EGL on iOS);
#                               else: pkg-config egl and glesv2 (Mesa on Debian), which
#                                 also defines PkgConfig::EGL / PkgConfig::GLES for the
#                                 tests' tests/test_*.cmake files.
#                               DYNEM_GL_CHOICE says which (for messages and the test).
# The library itself links no GL library on any platform: the host passes a loader
# (dynem_renderer_desc.get_proc_address; the Unity glue finds one at run time).

function(dynem_platform_defaults)
  if(CMAKE_SYSTEM_NAME STREQUAL "Android")
    set(platform Android)
  elseif(CMAKE_SYSTEM_NAME STREQUAL "iOS")
    set(platform iOS)
  elseif(CMAKE_SYSTEM_NAME)
    set(platform ${CMAKE_SYSTEM_NAME})
  else()
    set(platform ${CMAKE_HOST_SYSTEM_NAME})
  endif()
  set(bake ON)
  set(shared ON)
  if(platform STREQUAL "Android" OR platform STREQUAL "iOS")
    set(bake OFF)
  endif()
  if(platform STREQUAL "iOS")
    set(shared OFF)
  endif()
  set(DYNEM_PLATFORM ${platform} PARENT_SCOPE)
  set(DYNEM_DEFAULT_WITH_BAKE ${bake} PARENT_SCOPE)
  set(DYNEM_DEFAULT_SHARED_LIBS ${shared} PARENT_SCOPE)
endfunction()

# One interface target per GL library, whatever provides it.
function(dynem__platform_gl_target name)
  if(NOT TARGET dynem_platform::${name})
    add_library(dynem_platform::${name} INTERFACE IMPORTED GLOBAL)
  endif()
  set_property(TARGET dynem_platform::${name} PROPERTY INTERFACE_LINK_LIBRARIES ${ARGN})
endfunction()

function(dynem_platform_gl)
  if(NOT DYNEM_PLATFORM)
    message(FATAL_ERROR "platform.cmake: call dynem_platform_defaults() before dynem_platform_gl()")
  endif()
  if(DYNEM_PLATFORM STREQUAL "Android")
    # NO_DEFAULT_PATH would also skip the toolchain's sysroot: the toolchain file sets
    # CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY, so this finds the NDK's, not the host's.
    find_library(DYNEM_EGL_LIBRARY EGL)
    find_library(DYNEM_GLESV3_LIBRARY GLESv3)
    if(NOT DYNEM_EGL_LIBRARY OR NOT DYNEM_GLESV3_LIBRARY)
      message(FATAL_ERROR "Android: libEGL / libGLESv3 not found in the NDK sysroot (EGL: ${DYNEM_EGL_LIBRARY}, "
                          "GLESv3: ${DYNEM_GLESV3_LIBRARY}); configure with the NDK's android.toolchain.cmake")
    endif()
    dynem__platform_gl_target(egl ${DYNEM_EGL_LIBRARY})
    dynem__platform_gl_target(gles ${DYNEM_GLESV3_LIBRARY})
    set(choice "NDK: ${DYNEM_EGL_LIBRARY} ${DYNEM_GLESV3_LIBRARY}")
  elseif(DYNEM_PLATFORM STREQUAL "iOS")
    dynem__platform_gl_target(egl "")
    dynem__platform_gl_target(gles "-framework OpenGLES")
    set(choice "iOS: OpenGLES framework, no EGL")
  else()
    find_package(PkgConfig REQUIRED)
    pkg_check_modules(EGL REQUIRED IMPORTED_TARGET GLOBAL egl)
    pkg_check_modules(GLES REQUIRED IMPORTED_TARGET GLOBAL glesv2)
    dynem__platform_gl_target(egl PkgConfig::EGL)
    dynem__platform_gl_target(gles PkgConfig::GLES)
    set(choice "pkg-config: egl glesv2")
  endif()
  set(DYNEM_GL_CHOICE ${choice} PARENT_SCOPE)
endfunction()
