# Builds and runs the C controller from the sources generate.py wrote into $(OUT).
#   make -C examples/c_controller OUT=<dir> MUJOCO_FLAGS="$(python generate.py --flags)" [RUN_ARGS=...]
# (the top-level `make c-example` does all of it)
OUT     ?= ../../build/c_controller
CC      ?= gcc
CFLAGS  ?= -O2 -std=c99 -Wall -Werror -fno-fast-math -ffp-contract=off
HERE    := $(dir $(abspath $(lastword $(MAKEFILE_LIST))))

.PHONY: run
$(OUT)/controller: $(HERE)controller.c $(OUT)/star_step.c $(OUT)/star_monitor.c $(OUT)/star_case.h
	$(CC) $(CFLAGS) -I$(OUT) -o $@ $(HERE)controller.c $(OUT)/star_step.c $(OUT)/star_monitor.c $(MUJOCO_FLAGS) -lm

run: $(OUT)/controller
	$(OUT)/controller --summary $(OUT)/summary.json $(RUN_ARGS)
