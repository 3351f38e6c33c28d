# mountlab - build, test and run.
#
#   make          build ./mountlab (installs missing Debian packages first)
#   make run      build and open the console on the virtual rig
#   make test     build and run every test (unit, pty, SQLite, tmux console)
#   make asan     the same suite under AddressSanitizer + UBSan
#   make test-long  the checks beyond CI's time (the wrong file on outside_free_play)
#   make fuzz     libFuzzer targets for every parser, bounded time
#   make bench    benchmarks beside the scipy peer
#   make layers   check the layering walls (also part of make test)
#   make install  install the binary and mountlab(1) (PREFIX=/usr/local, DESTDIR)
#   make uninstall
#   make firmware the STM32F405 firmware, real and emulated boards (firmware/firmware.mk)
#   make format   lay out every C file as .clang-format says (format-check: only list them)
#
# Each target installs only the Debian packages it needs (scripts/deps.sh):
# building needs the build set, `test` the test set, `clean`, `layers` and
# `uninstall` none.
# Sources are found by folder: every core/*.c drivers/*.c db/*.c app/*.c ui/*.c goes
# into build/libmountlab.a; main.c is the dispatcher; bench/*.c is the
# benchmark program build/mountlab-bench (`mountlab bench` runs it; the
# library holds no benchmark code); tests/test_*.c are cmocka programs, one
# per module (linked with bench/hooks.o, the benchmarks' internal hooks, which
# some of them check); tests/e2e_*.sh are end-to-end scripts.

CC      ?= cc
BUILD   ?= build
PREFIX  ?= /usr/local
DESTDIR ?=
VERSION := $(shell cat VERSION)
OPT     ?= -O2
SAN     ?=
PKGS    := gsl libserialport sqlite3 ncursesw
CFLAGS  := -std=c11 -Wall -Wextra -Werror -Wshadow -Wno-missing-field-initializers -Wno-format-truncation \
           $(OPT) -g -D_GNU_SOURCE -I. -I$(BUILD) $(SAN)
LDLIBS  := -lm -lpthread

# Asked of pkg-config the first time a recipe needs them (after deps-build
# has installed pkg-config and the libraries), then remembered.
PKG_CFLAGS = $(eval PKG_CFLAGS := $$(shell pkg-config --cflags $(PKGS)))$(PKG_CFLAGS)
PKG_LIBS   = $(eval PKG_LIBS := $$(shell pkg-config --libs $(PKGS)))$(PKG_LIBS)

LIB_SRC := $(wildcard core/*.c drivers/*.c db/*.c app/*.c ui/*.c)
LIB_OBJ := $(LIB_SRC:%.c=$(BUILD)/%.o)
TEST_SRC := $(wildcard tests/test_*.c)
TEST_BIN := $(TEST_SRC:tests/%.c=$(BUILD)/tests/%)
HELPER_SRC := $(wildcard tests/helpers/*.c)
HELPER_OBJ := $(HELPER_SRC:%.c=$(BUILD)/%.o) $(BUILD)/bench/hooks.o
BENCH_SRC := $(wildcard bench/*.c)
BENCH_OBJ := $(BENCH_SRC:%.c=$(BUILD)/%.o)
BENCH_BIN := $(BUILD)/mountlab-bench

.SECONDARY: $(HELPER_OBJ) $(BENCH_OBJ)
.PHONY: all run test test-long asan fuzz bench layers clean test-unit test-e2e deps-build deps-test install uninstall FORCE
.PHONY: all run test asan fuzz bench layers format format-check clean test-unit test-e2e deps-test
all: mountlab $(BENCH_BIN)

deps-build:
	@scripts/deps.sh build

# The version: VERSION, plus the commit when built from a git checkout.
# Rewritten only when it changes, so a new commit relinks but rebuilds little.
$(BUILD)/build_version.h: FORCE | deps-build
	@mkdir -p $(BUILD)
	@c=$$(git rev-parse --short=12 HEAD 2>/dev/null); \
	 d=$$(git status --porcelain --untracked-files=no 2>/dev/null | head -c1); \
	 v="$(VERSION)$${c:+ (git $$c$${d:+, modified})}"; \
	 printf '#define ML_VERSION_STRING "%s"\n' "$$v" > $@.tmp; \
	 cmp -s $@.tmp $@ && rm -f $@.tmp || mv $@.tmp $@
$(BUILD)/ui/cli_help.o: $(BUILD)/build_version.h

# copied beside and renamed into place: a ./mountlab still running (a rig, a
# console) keeps its old file, and the new one lands ("Text file busy" otherwise)
mountlab: $(BUILD)/mountlab
	@cp $< $@.new && mv -f $@.new $@

$(BUILD)/mountlab: $(BUILD)/main.o $(BUILD)/libmountlab.a
	$(CC) $(CFLAGS) -o $@ $^ $(PKG_LIBS) $(LDLIBS)

$(BENCH_BIN): $(BENCH_OBJ) $(BUILD)/libmountlab.a
	$(CC) $(CFLAGS) -o $@ $^ $(PKG_LIBS) $(LDLIBS)

$(BUILD)/libmountlab.a: $(LIB_OBJ)
	@rm -f $@
	ar rcs $@ $^

$(BUILD)/%.o: %.c | deps-build
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) $(PKG_CFLAGS) -MMD -MP -c -o $@ $<

$(BUILD)/tests/%: tests/%.c $(HELPER_OBJ) $(BUILD)/libmountlab.a
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) $(PKG_CFLAGS) $(shell pkg-config --cflags cmocka) -o $@ $< $(HELPER_OBJ) \
	    $(BUILD)/libmountlab.a $(PKG_LIBS) $(shell pkg-config --libs cmocka) $(LDLIBS)

# The numerical core is worth the vectoriser (frequency responses, the sine
# fit's loops); the rest stays at OPT.
CORE_OPT ?= -O3
$(filter $(BUILD)/core/%,$(LIB_OBJ)): CFLAGS += $(CORE_OPT)

-include $(LIB_OBJ:.o=.d) $(BENCH_OBJ:.o=.d) $(BUILD)/main.d

run: mountlab
	./mountlab

# The benchmarks and their scipy peer go beside each other in libexec,
# where `mountlab bench` looks (ui/cli_bench.c).
install: mountlab $(BENCH_BIN)
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(PREFIX)/share/man/man1 $(DESTDIR)$(PREFIX)/libexec/mountlab
	install -m 755 mountlab $(DESTDIR)$(PREFIX)/bin/mountlab
	install -m 644 man/mountlab.1 $(DESTDIR)$(PREFIX)/share/man/man1/mountlab.1
	install -m 755 $(BENCH_BIN) $(DESTDIR)$(PREFIX)/libexec/mountlab/mountlab-bench
	install -m 644 bench/peer.py $(DESTDIR)$(PREFIX)/libexec/mountlab/peer.py

uninstall:
	rm -f $(DESTDIR)$(PREFIX)/bin/mountlab $(DESTDIR)$(PREFIX)/share/man/man1/mountlab.1 \
	    $(DESTDIR)$(PREFIX)/libexec/mountlab/mountlab-bench $(DESTDIR)$(PREFIX)/libexec/mountlab/peer.py
	-rmdir $(DESTDIR)$(PREFIX)/libexec/mountlab 2>/dev/null

deps-test:
	@scripts/deps.sh test

# ./mountlab is the default build's; other builds (asan) test their own binary.
test: deps-test layers format-check
	@$(MAKE) --no-print-directory $(if $(filter build,$(BUILD)),mountlab,$(BUILD)/mountlab) $(BENCH_BIN) $(TEST_BIN) firmware
	@scripts/runtests.sh $(BUILD) $(TEST_BIN)

# -Wno-restrict: at -O1 with the sanitizers, gcc 12 inlines snprintf into
# callers and reports overlaps between distinct members of one static object
# (a known false positive); the -O2 build keeps the warning as an error.
asan:
	@scripts/deps.sh test
	@$(MAKE) --no-print-directory BUILD=build-asan OPT=-O1 CORE_OPT= \
	    SAN="-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all -Wno-restrict" test

fuzz:
	@scripts/deps.sh fuzz
	@scripts/fuzz.sh $(or $(FUZZ_SECONDS),20)

# the checks beyond CI's time: tests/e2e_outside.sh with the wrong file on
# outside_free_play (about 45 minutes of one core)
test-long: deps-test
	@$(MAKE) --no-print-directory mountlab
	@MOUNTLAB_LONG=1 MOUNTLAB_BIN=$(CURDIR)/$(BUILD)/mountlab MOUNTLAB_TESTDATA=$(CURDIR)/tests/data \
	    sh tests/e2e_outside.sh

bench: mountlab $(BENCH_BIN)
	@scripts/deps.sh bench
	@scripts/bench.sh

layers:
	@scripts/layers.sh

format:
	@scripts/format.sh

format-check:
	@scripts/format.sh --check

clean:
	rm -rf build build-asan build-fuzz mountlab

# --- firmware (issue 18) -------------------------------------------------------
include firmware/firmware.mk
# the firmware's host-side unit tests build its pure parts with the host compiler
$(BUILD)/tests/test_fw $(BUILD)/tests/test_plant: FW_HOST_SRC = firmware/fw.c firmware/plant.c
$(BUILD)/tests/test_fw $(BUILD)/tests/test_plant: firmware/fw.c firmware/plant.c firmware/fw.h firmware/plant.h
$(BUILD)/tests/test_fw $(BUILD)/tests/test_plant: HELPER_OBJ += $(FW_HOST_SRC)
