# firmware.mk - `make firmware`: the STM32F405 firmware for both boards
# (included by the top-level Makefile; docs/firmware.md).
#
#   build/firmware/f405/mountlab-f405.elf   the real board (analog_adc.c)
#   build/firmware/qemu/mountlab-qemu.elf   the emulated board for qemu-system-arm
#                                           netduinoplus2 (analog_plant.c + the plant)
#
# drivers/proto.c is compiled unchanged and -ffreestanding, and its object
# may need nothing from a C library but memcpy/memset (checked here); the
# compiler's own runtime (libgcc's __aeabi_* double helpers: proto.c's
# finite64 check runs in software on this single-precision FPU) is allowed.

FW_CC   := arm-none-eabi-gcc
FW_SIZE := arm-none-eabi-size
FW_NM   := arm-none-eabi-nm
FW_ARCH := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
FW_CFLAGS := -std=c11 -Wall -Wextra -Werror -Wshadow -Wno-missing-field-initializers -Wno-format-truncation -O2 -g \
             -ffunction-sections -fdata-sections -D_GNU_SOURCE $(FW_ARCH) -I. -DANC_FLOAT
FW_LDFLAGS := $(FW_ARCH) -T firmware/stm32f405.ld -nostartfiles --specs=nano.specs --specs=nosys.specs \
              -Wl,--gc-sections -Wl,--no-warn-rwx-segments
FW_FLASH_MAX_KIB := 128
FW_RAM_MAX_KIB := 32
# QEMU's STM32F405 timers count a fixed clock of the machine (no RCC model)
FW_QEMU_TIMCLK ?= 1000000000

FW_COMMON := firmware/fw.c firmware/board_f405.c firmware/main.c firmware/startup.c core/anc.c
FW_F405_SRC := $(FW_COMMON) firmware/analog_adc.c
FW_QEMU_SRC := $(FW_COMMON) firmware/analog_plant.c firmware/plant.c \
               core/effects.c core/ueff.c core/params.c core/rng.c core/ml_err.c

FW_F405_OBJ := $(FW_F405_SRC:%.c=$(BUILD)/firmware/f405/%.o) $(BUILD)/firmware/f405/proto.o
FW_QEMU_OBJ := $(FW_QEMU_SRC:%.c=$(BUILD)/firmware/qemu/%.o) $(BUILD)/firmware/qemu/proto.o
FW_F405_ELF := $(BUILD)/firmware/f405/mountlab-f405.elf
FW_QEMU_ELF := $(BUILD)/firmware/qemu/mountlab-qemu.elf

.PHONY: firmware deps-firmware
firmware: deps-firmware $(FW_F405_ELF) $(FW_QEMU_ELF)
	@scripts/fw_size.sh $(FW_SIZE) $(FW_FLASH_MAX_KIB) $(FW_RAM_MAX_KIB) $(FW_F405_ELF) $(FW_QEMU_ELF)

deps-firmware:
	@scripts/deps.sh firmware

# core/ checks enum ranges that the EABI's short enums make trivially true
$(BUILD)/firmware/qemu/core/%.o: FW_CFLAGS += -Wno-type-limits
$(BUILD)/firmware/f405/core/%.o: FW_CFLAGS += -Wno-type-limits

$(BUILD)/firmware/f405/%.o: %.c
	@mkdir -p $(dir $@)
	$(FW_CC) $(FW_CFLAGS) -MMD -MP -c -o $@ $<
$(BUILD)/firmware/qemu/%.o: %.c
	@mkdir -p $(dir $@)
	$(FW_CC) $(FW_CFLAGS) -DBOARD_EMULATED -DBOARD_TIMCLK_HZ=$(FW_QEMU_TIMCLK)u -MMD -MP -c -o $@ $<

# the protocol, freestanding: the build proves drivers/proto.c needs no libc
$(BUILD)/firmware/%/proto.o: drivers/proto.c drivers/proto.h
	@mkdir -p $(dir $@)
	$(FW_CC) $(FW_CFLAGS) -ffreestanding -c -o $@ $<
	@undef=$$($(FW_NM) -u $@ | awk '{print $$2}' | grep -v -E '^(memcpy|memset|__aeabi_[a-z0-9]+)$$'); \
	 if [ -n "$$undef" ]; then echo "drivers/proto.c is not freestanding: needs $$undef" >&2; rm -f $@; exit 1; fi

$(FW_F405_ELF): $(FW_F405_OBJ) firmware/stm32f405.ld
	$(FW_CC) $(FW_LDFLAGS) -o $@ $(FW_F405_OBJ) -lm
$(FW_QEMU_ELF): $(FW_QEMU_OBJ) firmware/stm32f405.ld
	$(FW_CC) $(FW_LDFLAGS) -o $@ $(FW_QEMU_OBJ) -lm

-include $(FW_F405_OBJ:.o=.d) $(FW_QEMU_OBJ:.o=.d)
