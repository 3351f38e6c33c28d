build/core/params.o: core/params.c core/params.h core/ml_err.h
core/params.h:
core/ml_err.h:
