# The same example through pkg-config:  PKG_CONFIG_PATH=<prefix>/lib/pkgconfig make
CFLAGS ?= -O2 -Wall -std=c11
SRC ?= main.c
smodp_example_c: $(SRC)
	$(CC) $(CFLAGS) -o $@ $(SRC) $(shell pkg-config --cflags smodp) $(shell pkg-config --libs smodp)
