# shellmesh: one Makefile. Configs: release (default, build/), debug (build/debug/),
# sanitize (ASan+UBSan, build/sanitize/). Usage: make [config=debug] [target]
config ?= release
ifeq ($(config),release)
  B := build
  OPT := -O2 -g -DNDEBUG
else ifeq ($(config),debug)
  B := build/debug
  OPT := -O0 -g
else ifeq ($(config),sanitize)
  B := build/sanitize
  OPT := -O1 -g -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
else
  $(error unknown config '$(config)': use release, debug or sanitize)
endif

CC ?= cc
CXX ?= c++
ifeq ($(origin CC),default)
  CC := gcc
endif
ifeq ($(origin CXX),default)
  CXX := g++
endif
WARN := -Wall -Wextra -Wshadow -Wpointer-arith -Wformat=2
CFLAGS_ALL := -std=c11 -D_GNU_SOURCE $(OPT) $(WARN) -Wstrict-prototypes -Wmissing-prototypes \
  -ffp-contract=off -fopenmp -MMD -MP -I. -I/usr/include/cjson $(CFLAGS)
CXXFLAGS_ALL := -std=c++17 -D_GNU_SOURCE $(OPT) $(WARN) -ffp-contract=off -MMD -MP -I. $(CXXFLAGS)
LDLIBS_ALL := -fopenmp -lembree3 -ldraco -lmicrohttpd -lhiredis -lcjson -lpng -lgmp -lm -lpthread $(LDLIBS)
LDFLAGS_ALL := $(OPT) $(LDFLAGS)

CORE_SRC := $(wildcard core/*.c)
PROTO_SRC := $(wildcard proto/*.c)
PROTO_CXX := $(wildcard proto/*.cc)
SERVER_SRC := $(filter-out server/main.c,$(wildcard server/*.c))
LIB_OBJ := $(CORE_SRC:%.c=$(B)/obj/%.o) $(PROTO_SRC:%.c=$(B)/obj/%.o) $(PROTO_CXX:%.cc=$(B)/obj/%.o)
SERVER_OBJ := $(SERVER_SRC:%.c=$(B)/obj/%.o)
LIB := $(B)/libshellmesh.a
UNIT_SRC := $(wildcard tests/unit/test_*.c)
UNIT_BIN := $(UNIT_SRC:tests/unit/%.c=$(B)/tests/%)
BENCH_SRC := $(wildcard bench/*.c)
BENCH_BIN := $(BENCH_SRC:bench/%.c=$(B)/bench/%)
CLI := $(B)/shellmesh
SHELLD := $(if $(wildcard server/main.c),$(B)/shelld,)

.PHONY: all deps test unit integration run bench results clean
# keep intermediate objects (test and bench objects are otherwise deleted after linking,
# which also prints after the test summary)
.SECONDARY:
all: deps $(CLI) $(SHELLD) $(UNIT_BIN) $(BENCH_BIN)

deps:
	@./scripts/install-deps.sh

$(LIB): $(LIB_OBJ)
	@mkdir -p $(@D)
	ar rcs $@ $^

$(B)/obj/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_ALL) -c $< -o $@

$(B)/obj/%.o: %.cc
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS_ALL) -c $< -o $@

$(CLI): $(B)/obj/cli/shellmesh.o $(LIB)
	$(CXX) $(LDFLAGS_ALL) -o $@ $^ $(LDLIBS_ALL)

$(B)/shelld: $(B)/obj/server/main.o $(SERVER_OBJ) $(LIB)
	$(CXX) $(LDFLAGS_ALL) -o $@ $^ $(LDLIBS_ALL)

$(B)/tests/%: $(B)/obj/tests/unit/%.o $(SERVER_OBJ) $(LIB)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS_ALL) -o $@ $^ $(LDLIBS_ALL)

$(B)/bench/%: $(B)/obj/bench/%.o $(LIB)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS_ALL) -o $@ $^ $(LDLIBS_ALL)

# Every test: unit binaries (each test forked in isolation) and the integration scripts.
test: all
	@BUILD=$(B) ./tests/run.sh

unit: all
	@BUILD=$(B) ./tests/run.sh unit

run: all
	$(if $(SHELLD),$(SHELLD),$(error shelld is not built yet)) --host 127.0.0.1 --port 8080

bench: all
	@BUILD=$(B) ./bench/run.sh

# The method x mesh x resolution table of docs/RESULTS.md (about 15 minutes); also kept in
# $(B)/results.md.
results: all
	@RESOLUTIONS="$${RESOLUTIONS:-64 128 256}" ./scripts/results.sh $(B) | tee $(B)/results.md

clean:
	rm -rf build

-include $(shell find build -name '*.d' 2>/dev/null)
