build/core/effects.o: core/effects.c core/effects.h core/ml_err.h \
 core/params.h
core/effects.h:
core/ml_err.h:
core/params.h:
