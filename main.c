#include "core/mount.h"
#include <stdio.h>
#include <math.h>
int main(void){ mount_params p=params_nominal(); double complex k=mount_passive(&p,0); printf("%g %g\n", creal(k), creal(mount_passive(&p, 2e4*I))); 
 double w=sqrt((1/p.C1+1/p.C2)/p.I_i); printf("w0 %g f %g\n", w, w/2/M_PI);
 double best=0,bf=0; for(double f=1;f<100;f+=0.01){double m=cabs(mount_passive(&p,2*M_PI*f*I)); if(m>best){best=m;bf=f;}} printf("peak %g at %g\n",best,bf);
 printf("plunger %g\n", sqrt(p.k_s/p.m_s_bare));
 double complex c=mount_c_ftis(&p, 2*M_PI*40*I); printf("ftis40 %g %g\n", cabs(c), carg(c)*180/M_PI);
 return 0;}
