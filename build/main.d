build/main.o: main.c core/mount.h core/effects.h core/ml_err.h \
 core/params.h
core/mount.h:
core/effects.h:
core/ml_err.h:
core/params.h:
