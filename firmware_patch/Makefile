# hgdo as a Crazyflie out-of-tree controller app.
#
#   make CRAZYFLIE_BASE=/path/to/crazyflie-firmware      # a checkout of tag 2026.08
#   cfloader flash build/cf2.bin stm32-fw -w radio://0/80/2M/E7E7E7E7E7
#
# The controller core is compiled from the project's csrc/ (src/core/ holds symlinks to it,
# so the C that flies is the C that is tested).
CRAZYFLIE_BASE ?= ../../crazyflie-firmware
OOT_CONFIG := $(CURDIR)/app-config

ifeq ($(wildcard $(CRAZYFLIE_BASE)/tools/make/oot.mk),)
$(error CRAZYFLIE_BASE=$(CRAZYFLIE_BASE) is not a crazyflie-firmware checkout (no tools/make/oot.mk); pass CRAZYFLIE_BASE=/path/to/crazyflie-firmware)
endif

include $(CRAZYFLIE_BASE)/tools/make/oot.mk
