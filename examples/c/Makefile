# The same example through pkg-config:  PKG_CONFIG_PATH=<prefix>/lib/pkgconfig make
CFLAGS ?= -O2 -Wall -std=c11
smodp_example_c: main.c
	$(CC) $(CFLAGS) -o $@ main.c $(shell pkg-config --cflags smodp) $(shell pkg-config --libs smodp)
