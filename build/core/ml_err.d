build/core/ml_err.o: core/ml_err.c core/ml_err.h
core/ml_err.h:
