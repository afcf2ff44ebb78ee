# A scenario in plain C against the committed generated code (see closed_loop.c):
#   make && ./closed_loop 10 > a1.csv               # arm3, scenario A1
#   make MODEL=ur5 && ./closed_loop 4 > ur5.csv     # any built model, scenario TRACK
# GEN may point at a model built elsewhere: make MODEL=name GEN=ROOT/name/c
MODEL ?= arm3
SCENARIO ?= $(if $(filter arm3,$(MODEL)),A1,TRACK)
GEN ?= ../../generated/$(MODEL)/c
MODEL_UP := $(shell echo $(MODEL) | tr a-z A-Z)
CFLAGS = -std=c99 -O2 -Wall -Werror

# a stamp per model: switching MODEL (or SCENARIO, GEN) rebuilds closed_loop
STAMP = .built-$(MODEL)-$(SCENARIO)-$(subst /,_,$(GEN))

closed_loop: closed_loop.c $(GEN)/$(MODEL).c $(GEN)/$(MODEL).h $(GEN)/$(MODEL)_model.h $(STAMP)
	$(CC) $(CFLAGS) -I$(GEN) -DMODEL=$(MODEL) -DMODEL_UP=$(MODEL_UP) -DSCENARIO=$(SCENARIO) \
		closed_loop.c $(GEN)/$(MODEL).c -lm -o $@

$(STAMP):
	rm -f .built-*
	touch $@

clean:
	rm -f closed_loop .built-*

.PHONY: clean
