# shellmesh: one Makefile. Configs: release (default, build/), debug (build/debug/),
# sanitize (ASan+UBSan, build/sanitize/), tsan (ThreadSanitizer, build/tsan/), fuzz (clang,
# libFuzzer + ASan + UBSan, build/fuzz/; used by make fuzz). Usage: make [config=debug] [target]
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
else ifeq ($(config),tsan)
  B := build/tsan
  OPT := -O1 -g -fsanitize=thread -fno-omit-frame-pointer
else ifeq ($(config),fuzz)
  B := build/fuzz
  OPT := -O1 -g -fsanitize=address,undefined,fuzzer-no-link -fno-omit-frame-pointer \
    -fno-sanitize-recover=undefined
  CC := clang
  CXX := clang++
else
  $(error unknown config '$(config)': use release, debug, sanitize, tsan or fuzz)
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
FUZZ_SRC := $(wildcard tests/fuzz/fuzz_*.c)
FUZZ_NAMES := $(FUZZ_SRC:tests/fuzz/fuzz_%.c=%)
# the harnesses linked with tests/fuzz/replay.c (no libFuzzer): make test replays
# tests/fuzz/regressions/ and the seed corpora through them
REPLAY_BIN := $(FUZZ_NAMES:%=$(B)/fuzz/replay_%)
FUZZ_BIN := $(FUZZ_NAMES:%=$(B)/fuzz/fuzz_%)
FUZZ_SECONDS ?= 60
LOAD_BIN := $(B)/load/shload
CLI := $(B)/shellmesh
SHELLD := $(if $(wildcard server/main.c),$(B)/shelld,)

.PHONY: bench-tetgen bench-threads all deps test unit integration run bench results clean fuzz fuzz-build fuzz-run \
  load tsan
# keep intermediate objects (test and bench objects are otherwise deleted after linking,
# which also prints after the test summary)
.SECONDARY:
all: deps $(CLI) $(SHELLD) $(UNIT_BIN) $(BENCH_BIN) $(REPLAY_BIN) $(LOAD_BIN)

deps:
	@./scripts/install-deps.sh

$(LIB): $(LIB_OBJ)
	@mkdir -p $(@D)
	ar rcs $@ $^

# objects wait for the install step (order-only), so `make -j` on a fresh machine does not
# compile against headers that are still being installed
$(B)/obj/%.o: %.c | deps
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_ALL) -c $< -o $@

# the curvature flow's per-cell update vectorises only if floating point may be assumed not to
# trap (the selects then become blends); the arithmetic and its rounding are unchanged
$(B)/obj/core/force.o: CFLAGS_ALL += -fno-trapping-math

$(B)/obj/%.o: %.cc | deps
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS_ALL) -c $< -o $@

$(CLI): $(B)/obj/cli/shellmesh.o $(B)/obj/cli/remote.o $(LIB)
	$(CXX) $(LDFLAGS_ALL) -o $@ $^ $(LDLIBS_ALL) -lcurl

$(B)/shelld: $(B)/obj/server/main.o $(SERVER_OBJ) $(LIB)
	$(CXX) $(LDFLAGS_ALL) -o $@ $^ $(LDLIBS_ALL)

$(B)/tests/%: $(B)/obj/tests/unit/%.o $(SERVER_OBJ) $(LIB)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS_ALL) -o $@ $^ $(LDLIBS_ALL)

$(B)/bench/%: $(B)/obj/bench/%.o $(LIB)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS_ALL) -o $@ $^ $(LDLIBS_ALL)

$(B)/fuzz/replay_%: $(B)/obj/tests/fuzz/fuzz_%.o $(B)/obj/tests/fuzz/replay.o $(SERVER_OBJ) $(LIB)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS_ALL) -o $@ $^ $(LDLIBS_ALL)

$(B)/fuzz/fuzz_%: $(B)/obj/tests/fuzz/fuzz_%.o $(SERVER_OBJ) $(LIB)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS_ALL) -fsanitize=fuzzer -o $@ $^ $(LDLIBS_ALL)

$(B)/load/shload: $(B)/obj/tests/load/shload.o
	@mkdir -p $(@D)
	$(CC) $(LDFLAGS_ALL) -o $@ $^ -lm -lpthread

# libFuzzer: every harness for FUZZ_SECONDS (60) from its seeds in tests/fuzz/corpus/; a crash,
# leak, timeout or out-of-memory input is copied to tests/fuzz/regressions/NAME/.
fuzz: deps
	@$(MAKE) --no-print-directory config=fuzz fuzz-run

fuzz-build: $(FUZZ_BIN)

fuzz-run: fuzz-build
	@FUZZ_SECONDS=$(FUZZ_SECONDS) BUILD=$(B) ./tests/fuzz/run.sh $(FUZZ)

# The daemon's unit and API tests under ThreadSanitizer (tests/tsan.sh).
tsan: deps
	@$(MAKE) --no-print-directory config=tsan all
	@BUILD=build/tsan ./tests/tsan.sh

# Bounded load test on 127.0.0.1 (tests/load/run.sh; LOAD_SECONDS, default 30).
load: all
	@BUILD=$(B) ./tests/load/run.sh

# Every test: unit binaries (each test forked in isolation) and the integration scripts.
test: all
	@BUILD=$(B) ./tests/run.sh

unit: all
	@BUILD=$(B) ./tests/run.sh unit

run: all
	$(if $(SHELLD),$(SHELLD),$(error shelld is not built yet)) --host 127.0.0.1 --port 8080

bench: all
	@BUILD=$(B) ./bench/run.sh
	@BUILD=$(B) BENCH_TETGEN_OUT=$(B)/bench/vs_tetgen.md ./bench/vs_tetgen.sh
	@{ echo; echo "## 7. The whole default run against TetGen -pYq, side by side (bench/vs_tetgen.sh)"; \
	  echo; echo "Medians of 3 runs each, whole processes, 2 threads; stage columns are ours (the diagnostics seconds)."; \
	  echo; cat $(B)/bench/vs_tetgen.md; } >> docs/BENCHMARKS.md
	@BUILD=$(B) BENCH_THREADS_OUT=$(B)/bench/threads.md ./bench/threads.sh
	@{ echo; echo "## 8. Parallel efficiency per stage (bench/threads.sh)"; \
	  echo; echo "The default run with --threads 1 and 2, each stage's seconds from the diagnostics, medians of 3; efficiency = t1 / (2 t2)."; \
	  echo; cat $(B)/bench/threads.md; } >> docs/BENCHMARKS.md

# only the per-stage parallel efficiency (1 against 2 threads)
bench-threads: all
	@mkdir -p $(B)/bench
	@BUILD=$(B) BENCH_THREADS_OUT=$(B)/bench/threads.md ./bench/threads.sh

# only the side-by-side table against TetGen -pYq (every test mesh, the bunny x4/x16/x64)
bench-tetgen: all
	@mkdir -p $(B)/bench
	@BUILD=$(B) BENCH_TETGEN_OUT=$(B)/bench/vs_tetgen.md ./bench/vs_tetgen.sh

# The method x mesh x resolution table of docs/RESULTS.md (about 15 minutes); also kept in
# $(B)/results.md.
results: all
	@RESOLUTIONS="$${RESOLUTIONS:-64 128 256}" ./scripts/results.sh $(B) | tee $(B)/results.md
	@./scripts/quality.sh $(B) | tee $(B)/quality.md

clean:
	rm -rf build

-include $(shell find build -name '*.d' 2>/dev/null)
