# The PyPI wheels' exported CMake targets list include folders of the machine the wheels
# were built on (its Python and numpy headers), which do not exist here, and CMake stops
# at "includes non-existent path". keep_existing_includes(PKG ...) keeps the folders of
# those packages' generator targets that exist and adds this machine's Python and numpy
# headers (Python3_INCLUDE_DIRS, Python3_NumPy_INCLUDE_DIRS: find Python3 first). Only the
# imported targets of this build change; nothing outside the build is written.
function(keep_existing_includes)
  foreach(pkg ${ARGN})
    foreach(suffix rosidl_generator_py rosidl_typesupport_c rosidl_generator_c)
      set(target "${pkg}::${pkg}__${suffix}")
      if(TARGET ${target})
        get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
        set(kept "")
        if(dirs)
          foreach(dir ${dirs})
            if(EXISTS "${dir}")
              list(APPEND kept "${dir}")
            endif()
          endforeach()
        endif()
        list(APPEND kept ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
        set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
      endif()
    endforeach()
  endforeach()
endfunction()
