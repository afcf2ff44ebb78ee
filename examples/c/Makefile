# A scenario in plain C against generated code (see closed_loop.c):
#   make && ./closed_loop 10 > a1.csv                 # arm3, scenario A1
#   make MODEL=ur5 && ./closed_loop 4 > ur5.csv       # a built-in model, scenario TRACK
#   make MODEL=../../models/xarm7                     # any model folder (ROOT/<name>, written by
#                                                     # python -m codegen build), scenario TRACK
# MODEL is a built-in model's name (generated/<name>) or a model folder: any value holding a '/'.
# MODEL_DIR=ROOT/<name> names the folder explicitly (then MODEL defaults to its last part).
ifdef MODEL_DIR
  DIR := $(patsubst %/,%,$(MODEL_DIR))
else
  MODEL ?= arm3
  DIR := $(if $(findstring /,$(MODEL)),$(patsubst %/,%,$(MODEL)),../../generated/$(MODEL))
endif
NAME := $(notdir $(DIR))
SCENARIO ?= $(if $(filter arm3,$(NAME)),A1,TRACK)
GEN := $(DIR)/c
NAME_UP := $(shell echo $(NAME) | tr a-z A-Z)
CFLAGS = -std=c99 -O2 -Wall -Werror

ifeq ($(filter clean,$(MAKECMDGOALS)),)
ifeq ($(wildcard $(GEN)/$(NAME).c),)
$(error no generated C for model '$(NAME)' in $(GEN): give MODEL=<built-in name> or MODEL=<model folder> (ROOT/<name>, written by python -m codegen build --out ROOT))
endif
endif

# a stamp per model: switching MODEL (or SCENARIO, MODEL_DIR) rebuilds closed_loop
STAMP = .built-$(NAME)-$(SCENARIO)-$(shell echo '$(abspath $(DIR))' | cksum | cut -d' ' -f1)

closed_loop: closed_loop.c $(GEN)/$(NAME).c $(GEN)/$(NAME).h $(GEN)/$(NAME)_model.h $(STAMP)
	$(CC) $(CFLAGS) -I$(GEN) -DMODEL=$(NAME) -DMODEL_UP=$(NAME_UP) -DSCENARIO=$(SCENARIO) \
		closed_loop.c $(GEN)/$(NAME).c -lm -o $@

$(STAMP):
	rm -f .built-*
	touch $@

clean:
	rm -f closed_loop .built-*

.PHONY: clean
