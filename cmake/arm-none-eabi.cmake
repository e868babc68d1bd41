# Toolchain file: Cortex-M4F (STM32F405, Crazyflie 2.1) with Debian's gcc-arm-none-eabi and
# newlib. Flags are the firmware's (CRAZYFLIE.md, "Build flags").
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_NM arm-none-eabi-nm)
set(HGDO_SIZE_TOOL arm-none-eabi-size)
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
set(HGDO_M4_FLAGS -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -Os
  --specs=nano.specs)
set(CMAKE_C_FLAGS_INIT "")
set(CMAKE_BUILD_TYPE MinSizeRel CACHE STRING "" FORCE)
set(CMAKE_C_FLAGS_MINSIZEREL "" CACHE STRING "" FORCE)
