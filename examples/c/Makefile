# Scenario A1 in plain C against the committed generated code: `make && ./closed_loop 10 > a1.csv`
GEN = ../../generated/arm3/c
CFLAGS = -std=c99 -O2 -Wall -Werror

closed_loop: closed_loop.c $(GEN)/arm3.c $(GEN)/arm3.h $(GEN)/arm3_model.h
	$(CC) $(CFLAGS) -I$(GEN) closed_loop.c $(GEN)/arm3.c -lm -o $@

clean:
	rm -f closed_loop
