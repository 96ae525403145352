// The stream stage's moves of a box (three axes of 10^6 f64, x += v dt with a
// wrap), as a plain C loop on 1 and 2 threads: the memory bandwidth a stream
// pass can reach on this machine (docs/performance.md).
//   gcc -O2 -fopenmp scripts/stream-bandwidth.c -o /tmp/bw && /tmp/bw
#include <stdio.h>
#include <stdlib.h>
#include <omp.h>
#define N 1000000
int main(){
  double *x[3],*v[3];
  for(int a=0;a<3;a++){x[a]=malloc(N*8);v[a]=malloc(N*8);for(int i=0;i<N;i++){x[a][i]=i*1e-6;v[a][i]=1e-3;}}
  for(int rep=0;rep<3;rep++){
  for(int th=1;th<=2;th++){
    omp_set_num_threads(th);
    double t=omp_get_wtime();
    for(int it=0;it<20;it++){
      for(int a=0;a<3;a++){
        double *xa=x[a],*va=v[a];
        #pragma omp parallel for schedule(static)
        for(int i=0;i<N;i++){double y=xa[i]+va[i]*0.01; if(y>=2.0) y-=2.0; xa[i]=y;}
      }
    }
    t=(omp_get_wtime()-t)/20;
    printf("threads %d: %.3f ms per pass, %.1f GB/s (72 MB)\n",th,t*1e3,72e-3/t);
  }}
  return 0;
}
