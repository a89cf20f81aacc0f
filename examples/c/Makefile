# Builds the uavtraj C library with cargo, the C example against it, and runs it.
#
#   make -C examples/c run                     # cargo build --release, then build and run lab
#   make -C examples/c run PROFILE=debug       # the dev profile instead (target/debug)
#   make -C examples/c run ARGS="--duration 5 --speed 2"
#   make -C examples/c run CARGO= LIBDIR=/path/to/target/debug   # skip cargo, use that library
#   make -C examples/c lab-static              # link libuavtraj.a statically instead
#
# The program links the shared library with an rpath to LIBDIR, so it runs without
# LD_LIBRARY_PATH. Compile and link flags come from the generated uavtraj.pc through pkg-config,
# as any C project would use them: PKG_CONFIG_PATH=$(BUILD) pkg-config --cflags --libs uavtraj.
# Static linking needs Ipopt and the system libraries: pkg-config --libs uavtraj-static gives
# libuavtraj.a -lipopt -lstdc++ -lm -ldl -lpthread -lgcc_s (libstdc++ for the Ipopt shim;
# `--static --libs uavtraj` would still pick libuavtraj.so, which sits beside the archive).

ROOT := $(abspath $(CURDIR)/../..)
CARGO ?= cargo
PROFILE ?= release
CARGO_TARGET_DIR ?= $(ROOT)/target
# cargo names the dev profile's directory "debug"
PROFILE_DIR := $(if $(filter dev debug,$(PROFILE)),debug,$(PROFILE))
CARGO_PROFILE_FLAG := $(if $(filter dev debug,$(PROFILE)),,--profile $(PROFILE))
LIBDIR ?= $(CARGO_TARGET_DIR)/$(PROFILE_DIR)
INCLUDEDIR ?= $(ROOT)/include
BUILD ?= $(CURDIR)/build
VERSION := $(shell awk '/^\#define UAVTRAJ_VERSION_(MAJOR|MINOR|PATCH) /{v = v (v == "" ? "" : ".") $$3} END {print v}' $(INCLUDEDIR)/uavtraj.h)

CC ?= cc
CFLAGS ?= -O2 -g -Wall -Wextra -Werror -std=c11
PKG_CONFIG ?= pkg-config
PC := PKG_CONFIG_PATH=$(BUILD) $(PKG_CONFIG)
ARGS ?=

.PHONY: all run lib pc lab-static clean
all: $(BUILD)/lab

# With CARGO empty, the library in LIBDIR is used as it is.
lib:
ifneq ($(strip $(CARGO)),)
	cd $(ROOT) && $(CARGO) build -p uavtraj $(CARGO_PROFILE_FLAG)
endif
	@test -f $(LIBDIR)/libuavtraj.so || { echo "no $(LIBDIR)/libuavtraj.so: build it with cargo or set LIBDIR" >&2; exit 1; }

pc: $(BUILD)/uavtraj.pc $(BUILD)/uavtraj-static.pc
$(BUILD)/%.pc: %.pc.in $(INCLUDEDIR)/uavtraj.h
	mkdir -p $(BUILD)
	sed -e 's|@PREFIX@|$(ROOT)|' -e 's|@LIBDIR@|$(LIBDIR)|' -e 's|@INCLUDEDIR@|$(INCLUDEDIR)|' \
	    -e 's|@VERSION@|$(VERSION)|' $< > $@

$(BUILD)/lab: lab.c lib $(BUILD)/uavtraj.pc
	$(CC) $(CFLAGS) $$($(PC) --cflags uavtraj) -o $@ lab.c \
	    $$($(PC) --libs uavtraj) -Wl,-rpath,$(LIBDIR) -lm

$(BUILD)/lab-static: lab.c lib $(BUILD)/uavtraj-static.pc
	$(CC) $(CFLAGS) $$($(PC) --cflags uavtraj-static) -o $@ lab.c \
	    $$($(PC) --libs uavtraj-static)

lab-static: $(BUILD)/lab-static

run: $(BUILD)/lab
	$(BUILD)/lab $(ARGS)

clean:
	rm -rf $(BUILD)
