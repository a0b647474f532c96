/* main.c - placeholder entry until cmd/ lands in this commit series. */
#include <stdio.h>
int main(void) { fprintf(stderr, "kiln: no commands yet\n"); return 2; }
