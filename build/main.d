build/main.o: main.c ui/cli.h core/ml_err.h
ui/cli.h:
core/ml_err.h:
